"""DEMO3 resumes on the built-in task: after a kill between an evaluation and the next
checkpoint, from a corrupt checkpoint or episode file, and the CSV logs it leaves."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
import torch
from tiny_agent import TINY  # tests/demo3_agent is on sys.path (pytest prepend import mode)

from demo3_agent.config import Demo3Config
from demo3_agent.logger import Logger
from demo3_agent.train import build_parser, main, train
from stagegym.checkpoints import CheckpointError
from stagegym.dataclass_cli import parse_config

# random seeding to step 150 then a quarter update per step: the cheapest run with updates
FAST = [f"--{k.replace('_', '-')}={v}" for k, v in TINY.items()] + [
    "--mode=tdmpc2", "--obs=state", "--seed-steps=150", "--seed-burst=false", "--utd=0.25",
    "--eval-episodes=1", "--eval-every=100", "--checkpoint-every=200", "--save-video=false",
    "--no-progress",
]  # fmt: skip


def _steps(path: Path) -> list[int]:
    with path.open() as f:
        return [int(row["step"]) for row in csv.DictReader(f)]


def _curve(run: Path) -> list[int]:
    return [p["step"] for p in json.loads((run / "results.json").read_text())["curve"]]


def _config(tmp_path: Path, **overrides) -> dict:
    args = [*FAST, f"--run-dir={tmp_path}", "--run-name=toy"]
    args += [f"--{k}={v}" for k, v in overrides.items()]
    return parse_config(build_parser(), Demo3Config, args)[0].to_dict()


def _run(tmp_path: Path, *args: str) -> Path:
    assert main([*FAST, f"--run-dir={tmp_path}", "--run-name=toy", *args]) == 0
    return tmp_path / "toy"


def test_logger_writes_one_row_per_step(tmp_path: Path) -> None:
    logger = Logger(tmp_path, tensorboard=False)
    logger.log(100, {"train/loss": 1.0})
    logger.log(100, {"train/episode_success": 0.0})  # same step, other keys: the same row
    logger.log(200, {"train/loss": 0.5, "train/episode_success": 1.0})
    logger.close()
    with (tmp_path / "train.csv").open() as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["step", "train/loss", "train/episode_success"]
    assert rows[1:] == [["100", "1.0", "0.0"], ["200", "0.5", "1.0"]]


def test_resume_after_a_kill_between_evaluation_and_checkpoint(tmp_path: Path) -> None:
    run = _run(tmp_path, "--steps=200")
    at_200 = (run / "checkpoint.pt").read_bytes()
    _run(tmp_path, "--steps=300", "--resume")
    assert _curve(run) == [100, 200, 300]
    # the state a kill after the step-300 evaluation and before its checkpoint leaves
    (run / "checkpoint.pt").write_bytes(at_200)
    _run(tmp_path, "--steps=300", "--resume")
    assert _curve(run) == [100, 200, 300]  # every evaluation once, in order
    assert _steps(run / "eval.csv") == [100, 200, 300]  # eval.csv agrees
    train_steps = _steps(run / "train.csv")
    assert train_steps == sorted(set(train_steps)) and train_steps[-1] == 300
    assert len(list((run / "episodes").glob("episode_*.npz"))) == 3


def test_corrupt_checkpoints_and_episode_files(tmp_path: Path, capsys) -> None:
    run = _run(tmp_path, "--steps=200", "--checkpoint-every=100")
    latest = run / "checkpoint.pt"
    latest.write_bytes(latest.read_bytes()[:1000])  # a torn write on a full disk, say
    _run(tmp_path, "--steps=300", "--resume")
    warning = capsys.readouterr().err
    assert (
        f"warning: {latest}: unreadable checkpoint, corrupt or truncated (RuntimeError" in warning
    )
    assert f"resuming from {run / 'checkpoint.prev.pt'} instead" in warning
    assert _curve(run) == [100, 200, 300]
    assert _steps(run / "eval.csv") == [100, 200, 300]
    episode = run / "episodes" / "episode_000001.npz"
    episode.write_bytes(episode.read_bytes()[:500])
    with pytest.raises(CheckpointError, match=rf"{episode}: unreadable episode file, corrupt"):
        train(Demo3Config(**_config(tmp_path, steps=400)), resume=True, progress=False)
    for path in (run / "checkpoint.pt", run / "checkpoint.prev.pt"):
        path.write_bytes(b"not a checkpoint")
    assert main([*FAST, f"--run-dir={tmp_path}", "--run-name=toy", "--steps=400", "--resume"]) == 1
    error = capsys.readouterr().err
    assert "error: no readable checkpoint to resume from: " in error
    assert f"{run / 'checkpoint.pt'}: unreadable checkpoint, corrupt or truncated (Unp" in error
    assert f"{run / 'checkpoint.prev.pt'}: unreadable checkpoint" in error


def _results(run: Path) -> dict:
    return json.loads((run / "results.json").read_text())


def test_resuming_a_finished_run_keeps_its_speed_and_budget(tmp_path: Path, capsys) -> None:
    run = _run(tmp_path, "--steps=200")
    before = _results(run)
    assert before["budget"] == 200 and before["complete"]
    args = [*FAST, f"--run-dir={tmp_path}", "--run-name=toy", "--resume"]
    # nothing left to do: the speed stays the whole run's, not the few seconds of the resume
    assert main([*args, "--steps=200"]) == 0
    after = _results(run)
    assert after["budget"] == 200 and after["steps"] == 200
    assert after["hours_per_100k"] == pytest.approx(before["hours_per_100k"], rel=0.1)
    # a budget below what was done is refused, and leaves the run as it was
    capsys.readouterr()
    assert main([*args, "--steps=150"]) == 1
    error = capsys.readouterr().err
    assert "--steps 150 is below the 200 steps this run has done" in error, error
    assert json.loads((run / "config.json").read_text())["steps"] == 200
    assert _results(run)["budget"] == 200


def test_a_resumed_runs_speed_is_the_whole_runs(tmp_path: Path) -> None:
    run = _run(tmp_path, "--steps=200")
    first = _results(run)["hours_per_100k"]
    _run(tmp_path, "--steps=300", "--resume")
    state = torch.load(run / "checkpoint.pt", weights_only=True)["state"]
    assert state["phase2_steps"] == 300  # 200 timed by the first process, 100 by the second
    whole = state["phase2_seconds"] / 3600 / 300 * 100_000
    assert _results(run)["hours_per_100k"] == pytest.approx(whole, rel=0.1)
    assert state["phase2_seconds"] >= first * 3600 * 200 / 100_000 * 0.9
