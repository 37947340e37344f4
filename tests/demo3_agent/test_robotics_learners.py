"""Every learner runs on the Gymnasium-Robotics tasks: a tiny DEMO3 run (state observations,
the shipped demos for FetchPickAndPlace; plain TD-MPC2 mode on FrankaKitchen, which ships
none yet) and a short SAC run, each through its command line as the harness calls it."""

from __future__ import annotations

import subprocess
import sys

import pytest
from tiny_agent import TINY  # tests/demo3_agent is on sys.path (pytest prepend import mode)

from stagegym.evaluation import read_results

pytestmark = [pytest.mark.robotics, pytest.mark.slow]

_TASKS = ["StageGym/FetchPickAndPlace-v0", "StageGym/FrankaKitchen-v0"]


def _run(command, timeout=600):
    done = subprocess.run(command, capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, done.stderr[-3000:]
    return done


@pytest.mark.parametrize("task", _TASKS, ids=["Fetch", "Kitchen"])
def test_demo3_tiny_run(tmp_path, task):
    flags = [f"--{k.replace('_', '-')}={v}" for k, v in TINY.items() if k != "task"]
    extra = (
        ["--bc-steps=40", "--bc-eval-every=20", "--seed-steps=50"]
        if "Fetch" in task
        else ["--mode=tdmpc2", "--seed-steps=100"]
    )
    _run([sys.executable, "-m", "demo3_agent.train", "--task", task, "--obs", "state",
          "--steps", "200", *flags, *extra, "--eval-every=200", "--eval-episodes=1",
          f"--run-dir={tmp_path}", "--run-name=r", "--no-progress"])  # fmt: skip
    results = read_results(tmp_path / "r")
    # the agent finishes the episode under way: FrankaKitchen's 280-step one runs past 200
    assert results["complete"] and results["curve"][-1]["step"] >= 200


@pytest.mark.parametrize("task", _TASKS, ids=["Fetch", "Kitchen"])
def test_sac_short_run(tmp_path, task):
    _run([sys.executable, "-m", "stagegym.baselines.train", "--algo", "sac",
          "--learned-reward", "false", "--task", task, "--obs", "state", "--seed", "1",
          "--steps", "300", "--run-dir", str(tmp_path), "--run-name", "s",
          "--eval-every", "300", "--eval-episodes", "1", "--no-progress"])  # fmt: skip
    results = read_results(tmp_path / "s")
    assert results["complete"] and results["curve"][-1]["step"] == 300
