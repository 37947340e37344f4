"""StageGym as a user installs it: a built wheel (and the sdist) carries the shipped demos.

The wheel is built from this checkout, installed without dependencies into a fresh venv whose
dependencies come from the running interpreter's site-packages (a ``.pth`` file), and used from
a folder outside the checkout: ``load(task)`` finds the shipped demos and the DEMO3 smoke
preset trains, both importing the installed package.
"""

from __future__ import annotations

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


@pytest.mark.slow
def test_an_installed_wheel_loads_demos_and_trains(wheel: Path, tmp_path: Path):
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    site = Path(
        subprocess.run(
            [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            check=True, capture_output=True, text=True,
        ).stdout.strip()
    )  # fmt: skip
    # the dependencies: the running interpreter's site-packages, after the venv's own
    deps = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    (site / "zz_deps.pth").write_text("".join(f"{d}\n" for d in sorted(deps)))
    # pip from the running interpreter installs into the venv (the venv has none of its own)
    subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "-q",
         str(wheel)],
        check=True, env=_clean_env(),
    )  # fmt: skip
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
