"""StageGym as a user installs it: a built wheel (and the sdist) carries the shipped demos.

The wheel is built from this checkout, installed without dependencies into a fresh venv whose
dependencies come from the running interpreter's site-packages (a ``.pth`` file), and used from
a folder outside the checkout: ``load(task)`` finds the shipped demos and the DEMO3 smoke
preset trains, both importing the installed package. A second venv gets only the wheel's core
requirements (and theirs), linked from the same site-packages: there the built-in task and the
demo tools run, torch does not import, and a command that needs it names its extra.
"""

from __future__ import annotations

import importlib.metadata
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tarfile
import zipfile
from pathlib import Path

import pytest
from packaging.requirements import Requirement

ROOT = Path(__file__).resolve().parents[1]
MANIFEST = ROOT / "stagegym" / "datasets" / "manifest.json"


def _shipped_names() -> set[str]:
    data = json.loads(MANIFEST.read_text())
    return {entry["file"] for entry in data["datasets"].values()}


def _clean_env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "STAGEGYM_DATASETS")}
    env["OMP_NUM_THREADS"] = "1"
    return env


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A copy of the checkout to build from: setuptools writes ``build/`` and ``*.egg-info``
    into the tree it builds, and parallel test workers must not share those."""
    dest = tmp_path_factory.mktemp("src") / "stagegym"
    skip = shutil.ignore_patterns(
        ".git",
        ".venv",
        "runs",
        "build",
        "dist",
        "*.egg-info",
        "__pycache__",
        ".*_cache",
        ".hypothesis",
        "generated",
    )
    shutil.copytree(ROOT, dest, ignore=skip)
    return dest


@pytest.fixture(scope="module")
def wheel(source: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
         "-w", str(out), str(source)],
        check=True, cwd=out, env=_clean_env(),
    )  # fmt: skip
    (path,) = out.glob("stagegym-*.whl")
    return path


def test_the_manifest_names_its_files():
    names = _shipped_names()
    assert names and all(n.endswith(".hdf5") for n in names)
    assert all((MANIFEST.parent / n).is_file() for n in names)


@pytest.mark.slow
def test_the_wheel_carries_the_demos_and_the_manifest(wheel: Path):
    with zipfile.ZipFile(wheel) as zf:
        members = set(zf.namelist())
    assert "stagegym/datasets/manifest.json" in members
    missing = {n for n in _shipped_names() if f"stagegym/datasets/{n}" not in members}
    assert not missing, f"the wheel lacks {sorted(missing)}"
    assert not any("/generated/" in m for m in members)


def _venv(path: Path, deps: set[str]) -> tuple[Path, Path]:
    """A venv without pip whose extra import paths are ``deps`` (after its own site-packages);
    its python and its site-packages."""
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(path)], check=True)
    py = path / "bin" / "python"
    site = Path(
        subprocess.run(
            [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            check=True, capture_output=True, text=True,
        ).stdout.strip()
    )  # fmt: skip
    (site / "zz_deps.pth").write_text("".join(f"{d}\n" for d in sorted(deps)))
    return py, site


def _install(wheel: Path, py: Path) -> None:
    # pip from the running interpreter installs into the venv (the venv has none of its own)
    subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "-q",
         str(wheel)],
        check=True, env=_clean_env(),
    )  # fmt: skip


def _core_requirements(wheel: Path) -> list[str]:
    """The wheel's ``Requires-Dist`` lines that no extra guards."""
    with zipfile.ZipFile(wheel) as zf:
        (name,) = [n for n in zf.namelist() if n.endswith(".dist-info/METADATA")]
        metadata = zf.read(name).decode()
    lines = [line.split(":", 1)[1].strip() for line in metadata.splitlines()
             if line.startswith("Requires-Dist:")]  # fmt: skip
    return [r for r in lines if "extra ==" not in str(Requirement(r).marker or "")]


def _link_closure(requirements: list[str], folder: Path) -> set[str]:
    """Link the installed distributions of ``requirements``, and of their requirements in
    turn, from the running interpreter's site-packages into ``folder``; their names."""
    folder.mkdir()
    todo, seen = [Requirement(r).name for r in requirements], set()
    while todo:
        dist = importlib.metadata.distribution(todo.pop())
        name = dist.metadata["Name"].lower().replace("_", "-")
        if name in seen:
            continue
        seen.add(name)
        for line in dist.requires or []:
            requirement = Requirement(line)
            if requirement.marker is None or requirement.marker.evaluate({"extra": ""}):
                todo.append(requirement.name)
        tops = {f.parts[0] for f in dist.files or []} - {"..", "__pycache__"}  # not bin/, .pyc
        for top in tops:
            target = Path(dist.locate_file(top))
            if target.exists() and not (folder / top).exists():
                (folder / top).symlink_to(target)
    return seen


@pytest.mark.slow
def test_an_installed_wheel_loads_demos_and_trains(wheel: Path, tmp_path: Path):
    # the dependencies: the running interpreter's site-packages, after the venv's own
    deps = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    py, site = _venv(tmp_path / "venv", deps)
    _install(wheel, py)
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {**_clean_env(), "STAGEGYM_CACHE": str(tmp_path / "cache")}

    def run(*args: str) -> str:
        proc = subprocess.run(
            [str(py), *args], cwd=work, env=env, capture_output=True, text=True, timeout=600
        )
        assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
        return proc.stdout

    out = run(
        "-c",
        "import stagegym; print(stagegym.__file__); from stagegym.demos import load;"
        "print(len(load('StageGym/ToyPickPlace-v0', render=False)))",
    )
    where, count = out.split()[-2:]
    assert Path(where).resolve().is_relative_to(site.resolve()), where
    assert int(count) > 0
    run("-m", "demo3_agent.train", "--task", "ToyPickPlace", "--preset", "smoke", "--steps",
        "300", "--run-dir", str(tmp_path / "run"), "--threads", "1")  # fmt: skip
    assert (tmp_path / "run").is_dir()
    imported = run("-c", "import demo3_agent; print(demo3_agent.__file__)").strip()
    assert Path(imported).resolve().is_relative_to(site.resolve()), imported


@pytest.mark.slow
def test_the_sdist_carries_the_demos_and_the_manifest(source: Path, tmp_path: Path):
    script = (
        "import sys; from setuptools import build_meta;print(build_meta.build_sdist(sys.argv[1]))"
    )
    proc = subprocess.run(
        [sys.executable, "-c", script, str(tmp_path)],
        cwd=source, env=_clean_env(), check=True, capture_output=True, text=True,
    )  # fmt: skip
    name = proc.stdout.strip().splitlines()[-1]
    with tarfile.open(tmp_path / name) as tf:
        members = {m.split("/", 1)[1] for m in tf.getnames() if "/" in m}
    assert "stagegym/datasets/manifest.json" in members
    missing = {n for n in _shipped_names() if f"stagegym/datasets/{n}" not in members}
    assert not missing, f"the sdist lacks {sorted(missing)}"


@pytest.mark.slow
def test_the_core_install_runs_without_torch(wheel: Path, tmp_path: Path):
    core = _core_requirements(wheel)
    assert core and not [r for r in core if Requirement(r).name == "torch"], core
    linked = _link_closure(core, tmp_path / "core")
    assert "torch" not in linked and {"gymnasium", "h5py", "numpy"} <= linked
    py, site = _venv(tmp_path / "venv", {str(tmp_path / "core")})
    _install(wheel, py)
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {**_clean_env(), "STAGEGYM_CACHE": str(tmp_path / "cache")}

    def run(*args: str, code: int = 0) -> subprocess.CompletedProcess[str]:
        proc = subprocess.run(args, cwd=work, env=env, capture_output=True, text=True, timeout=300)
        assert proc.returncode == code, proc.stdout[-3000:] + proc.stderr[-3000:]
        return proc

    run(str(py), "-c", "import stagegym, gymnasium as gym; env = gym.make('StageGym/"
        "ToyPickPlace-v0'); env.reset(seed=0); env.step(env.action_space.sample())")  # fmt: skip
    stagegym = str(py.parent / "stagegym")
    shipped = run(str(py), "-c", "from stagegym.demos.manifest import datasets_dir;"
                  "print(datasets_dir() / 'ToyPickPlace.hdf5')").stdout.strip()  # fmt: skip
    assert Path(shipped).resolve().is_relative_to(site.resolve()), shipped
    out = run(stagegym, "demos", "inspect", shipped, "--width", "120").stdout
    assert "StageGym/ToyPickPlace-v0" in out and "10/10" in out
    assert "ToyStack" in run(stagegym, "list").stdout
    assert "No module named 'torch'" in run(str(py), "-c", "import torch", code=1).stderr
    err = run(stagegym, "train", "demo3", "--task", "ToyPickPlace", code=2).stderr
    assert "pip install 'stagegym[agent]'" in err and "Traceback" not in err, err
