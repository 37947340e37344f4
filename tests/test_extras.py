"""The dependency split: the core install needs no torch, and every optional import names the
extra of ``pyproject.toml`` that brings it (:mod:`stagegym.extras`)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from stagegym.errors import ExtraNotInstalledError, SimulatorNotInstalledError
from stagegym.extras import EXTRAS, missing_extra, require

ROOT = Path(__file__).resolve().parents[1]
#: import name -> the distribution an extra lists for it
DISTRIBUTIONS = {
    "torch": "torch",
    "matplotlib": "matplotlib",
    "scipy": "scipy",
    "yaml": "pyyaml",
    "tensorboard": "tensorboard",
    "stable_baselines3": "stable-baselines3",
}
#: the modules of stagegym that need an extra to import (and demo3_agent, all of it: the
#: ``agent`` extra); every other module imports from the core install alone
NEED_AN_EXTRA = {
    "stagegym.devices": "reward",
    "stagegym.reward.data": "reward",
    "stagegym.reward.discriminators": "reward",
    "stagegym.reward.encoders": "reward",
    "stagegym.reward.learner": "reward",
    "stagegym.reward.quality": "reward",
    "stagegym.wrappers": "reward",
    "stagegym.wrappers.discriminator": "reward",
    "stagegym.demos.torch_dataset": "torch",
    "stagegym.baselines.buffers": "baselines",
    "stagegym.baselines.train": "baselines",
}
#: what the subprocess below hides: the extras' packages and the simulators (the core alone)
HIDDEN = (*DISTRIBUTIONS, "mani_skill", "sapien", "metaworld", "mujoco", "robosuite",
          "gymnasium_robotics", "ray", "minari", "moviepy")  # fmt: skip


def _pyproject() -> dict:
    tomllib = pytest.importorskip("tomllib")  # Python 3.11+
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def _names(requirements: list[str]) -> set[str]:
    return {re.split(r"[<>=!~\[; ]", r, maxsplit=1)[0].lower() for r in requirements}


def _extra_packages(extras: dict[str, list[str]], extra: str) -> set[str]:
    """The distributions ``extra`` brings, through ``stagegym[...]`` references."""
    names: set[str] = set()
    for requirement in extras[extra]:
        nested = re.fullmatch(r"stagegym\[([^\]]+)\]", requirement)
        if nested:
            for inner in nested.group(1).split(","):
                names |= _extra_packages(extras, inner.strip())
        else:
            names |= _names([requirement])
    return names


def test_the_core_requirements_hold_no_extra_package():
    project = _pyproject()["project"]
    core = _names(project["dependencies"])
    assert not core & set(DISTRIBUTIONS.values()), core
    assert {"gymnasium", "numpy", "h5py"} <= core


def test_every_named_extra_exists_and_brings_the_module():
    extras = _pyproject()["project"]["optional-dependencies"]
    assert set(EXTRAS) <= set(extras)
    call = re.compile(r"""(?:missing_extra|require)\(\s*"([\w.]+)",\s*"(\w+)\"""")
    seen = 0
    for path in [*ROOT.glob("stagegym/**/*.py"), *ROOT.glob("demo3_agent/**/*.py")]:
        for module, extra in call.findall(path.read_text()):
            root = module.split(".")[0]
            if root not in DISTRIBUTIONS:
                continue  # a doctest's example module
            seen += 1
            assert extra in EXTRAS, f"{path.name}: unknown extra {extra!r}"
            assert DISTRIBUTIONS[root] in _extra_packages(extras, extra), (path.name, extra)
    assert seen >= 20
    everything = _extra_packages(extras, "all")
    assert all(_extra_packages(extras, e) <= everything for e in EXTRAS)


def test_missing_extra_names_the_extra_and_the_cpu_torch():
    exc = missing_extra("torch_not_here", "agent", "demo3_agent")
    assert isinstance(exc, ImportError) and exc.name == "torch_not_here"
    assert "pip install 'stagegym[agent]'" in str(exc) and "(not installed)" in str(exc)
    assert "download.pytorch.org/whl/cpu" in str(missing_extra("torch", "reward", "x"))
    broken = missing_extra("numpy", "reward", "x", ImportError("libfoo.so"))
    assert "numpy (failed to import: libfoo.so)" in str(broken)  # installed, but broken
    with pytest.raises(ExtraNotInstalledError, match=r"stagegym\[harness\]"):
        require("no_such_module_here", "harness", "the report")
    assert issubclass(SimulatorNotInstalledError, ExtraNotInstalledError)


_SCRIPT = r"""
import importlib, sys

class Hide:  # as if the core install were all there is
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in HIDDEN:
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)

sys.meta_path.insert(0, Hide())
import gymnasium as gym
import stagegym
env = gym.make("StageGym/ToyPickPlace-v0")
env.reset(seed=0)
env.step(env.action_space.sample())
from stagegym.demos import load
ds = load("StageGym/ToyPickPlace-v0")
ds.validate(env)
ds.sample(4, horizon=3)
from stagegym.errors import ExtraNotInstalledError
for name in NAMES:
    try:
        importlib.import_module(name)
    except ExtraNotInstalledError as exc:
        print("EXTRA", name, str(exc).split("stagegym[")[1].split("]")[0])
    except ImportError as exc:
        print("FAILED", name, exc)
    else:
        print("OK", name)
hidden = sorted(m for m in sys.modules if m.split(".")[0] in HIDDEN)
print("LOADED", hidden)
"""


def _modules() -> list[str]:
    names = []
    for path in sorted([*ROOT.glob("stagegym/**/*.py"), *ROOT.glob("demo3_agent/**/*.py")]):
        parts = path.relative_to(ROOT).with_suffix("").parts
        if parts[-1] == "__main__":
            continue  # runs the command line
        names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names


def test_the_core_imports_and_runs_without_any_extra(tmp_path):
    script = _SCRIPT.replace("HIDDEN", repr(HIDDEN)).replace("NAMES", repr(_modules()))
    env = {"PYTHONPATH": str(ROOT), "STAGEGYM_CACHE": str(tmp_path), "OMP_NUM_THREADS": "1"}
    proc = subprocess.run(
        [sys.executable, "-c", script], cwd=tmp_path, env=env, capture_output=True, text=True,
        timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = [line.split() for line in proc.stdout.splitlines()]
    assert ["LOADED", "[]"] in lines
    extra = {words[1]: words[2] for words in lines if words[0] == "EXTRA"}
    failed = [words for words in lines if words[0] == "FAILED"]
    assert not failed, failed
    agent = {name: extra.pop(name) for name in list(extra) if name.startswith("demo3_agent")}
    assert set(agent.values()) == {"agent"} and "demo3_agent.config" in agent
    # stagegym.envs.* import their simulators lazily, so only these need an extra
    assert extra == NEED_AN_EXTRA, set(extra.items()) ^ set(NEED_AN_EXTRA.items())
