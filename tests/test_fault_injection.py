"""Fault injection: a DEMO3 run and a SAC run (tiny, on the built-in task) are SIGKILLed at a
seeded random point, then resumed with ``--resume``. The resumed run reaches its budget,
``results.json``'s curve holds every evaluation once and in order (as ``eval.csv`` /
``progress.csv`` do), the logs' step column increases strictly and the checkpoint loads.

One kill point per learner by default; two more each are marked ``slow`` (``make test-fast``
leaves them out).
"""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

BUDGET = 300
EVALS = [100, 200, 300]  # ToyPickPlace's episodes are 100 steps: one evaluation each
DEMO3 = [
    "--task=StageGym/ToyPickPlace-v0", "--mode=tdmpc2", "--obs=state", "--model-size=1M",
    "--latent-dim=32", "--mlp-dim=64", "--enc-dim=32", "--num-q=2", "--num-samples=16",
    "--num-elites=4", "--num-pi-trajs=4", "--iterations=2", "--batch-size=16", "--device=cpu",
    "--seed-steps=150", "--seed-burst=false", "--utd=0.25", "--eval-episodes=1",
    "--eval-every=100", "--checkpoint-every=100", "--save-video=false", "--no-progress",
    f"--steps={BUDGET}",
]  # fmt: skip
SAC = [
    "--task=ToyPickPlace", "--obs=state", "--learning-starts=100", "--batch-size=50",
    "--eval-every=100", "--eval-episodes=1", "--device=cpu", "--threads=1", "--no-progress",
    f"--steps={BUDGET}",
]  # fmt: skip
# more kill points: -m slow (each DEMO3 point costs ~30 s, a SAC one ~15 s on a busy CPU)
SLOW_SEEDS = [pytest.param(seed, marks=pytest.mark.slow) for seed in (1, 2)]


def _steps(path: Path, key: str = "step") -> list[int]:
    with path.open() as f:
        rows = list(csv.DictReader(f))
    assert all(None not in row for row in rows), f"{path}: a row longer than its header"
    steps = [int(float(row[key])) for row in rows]
    assert steps == sorted(set(steps)), f"{path}: steps not strictly increasing: {steps}"
    return steps


def _kill_and_resume(
    module: str,
    args: list[str],
    run: Path,
    progress: Callable[[Path], int],
    seed: int,
    resume: Callable[[list[str]], int],
) -> dict:
    """Start the trainer, SIGKILL it once ``progress(run)`` passes a seeded random step (and
    a seeded random delay), resume it in this process; the final ``results.json``."""
    rng = np.random.default_rng(seed)
    target, delay = int(rng.integers(10, BUDGET - 100)), float(rng.uniform(0, 0.5))
    where = [f"--run-dir={run.parent}", f"--run-name={run.name}"]
    command = [sys.executable, "-m", module, *args, *where]
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 300
    while proc.poll() is None and progress(run) < target and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(delay)
    proc.send_signal(signal.SIGKILL)
    _, err = proc.communicate()
    assert proc.returncode == -signal.SIGKILL, f"finished before the kill at {target}: {err}"
    assert resume([*args, *where, "--resume"]) == 0
    results = json.loads((run / "results.json").read_text())
    assert results["complete"] and results["steps"] == BUDGET
    assert [p["step"] for p in results["curve"]] == EVALS  # every evaluation once, in order
    return results


def _episodes_done(run: Path) -> int:
    return 100 * len(list((run / "episodes").glob("episode_*.npz")))


def _logged_step(run: Path) -> int:
    try:
        last = (run / "progress.csv").read_text().strip().splitlines()[-1]
        return int(float(last.split(",")[0]))
    except (OSError, IndexError, ValueError):  # not there yet, or the header only
        return 0


@pytest.mark.parametrize("seed", [0, *SLOW_SEEDS])
def test_demo3_survives_a_kill(tmp_path: Path, seed: int) -> None:
    import torch

    from demo3_agent.train import main

    run = tmp_path / "demo3"
    _kill_and_resume("demo3_agent.train", DEMO3, run, _episodes_done, seed, main)
    assert _steps(run / "eval.csv") == EVALS
    assert _steps(run / "train.csv")[-1] == BUDGET
    assert len(list((run / "episodes").glob("episode_*.npz"))) == BUDGET // 100
    checkpoint = torch.load(run / "checkpoint.pt", weights_only=True)
    assert checkpoint["state"]["step"] == BUDGET
    assert [p["step"] for p in checkpoint["state"]["curve"]] == EVALS
    # the checkpoint loads into the agent: a resume of the complete run
    assert main([*DEMO3, f"--run-dir={tmp_path}", "--run-name=demo3", "--resume"]) == 0


@pytest.mark.parametrize("seed", [0, *SLOW_SEEDS])
def test_sac_survives_a_kill(tmp_path: Path, seed: int) -> None:
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import SAC as SACModel

    from stagegym.baselines.train import main

    run = tmp_path / "sac"
    _kill_and_resume("stagegym.baselines.train", SAC, run, _logged_step, seed, main)
    steps = _steps(run / "progress.csv", "time/total_timesteps")
    assert steps[-1] == BUDGET
    with (run / "progress.csv").open() as f:
        evaluated = [int(float(r["time/total_timesteps"])) for r in csv.DictReader(f)
                     if r["eval/return"]]  # fmt: skip
    assert evaluated == EVALS
    model = SACModel.load(run / "checkpoint" / "model.zip", device="cpu")
    model.load_replay_buffer(run / "checkpoint" / "replay_buffer.pkl")
    assert model.num_timesteps == BUDGET and model.replay_buffer.size() == BUDGET
    state = json.loads((run / "checkpoint" / "state.json").read_text())
    assert state["step"] == BUDGET
