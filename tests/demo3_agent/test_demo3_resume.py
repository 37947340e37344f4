"""DEMO3 resumes on the built-in task: after a kill between an evaluation and the next
checkpoint, from a corrupt checkpoint or episode file, and the CSV logs it leaves."""

from __future__ import annotations

import csv
import errno
import gc
import io
import json
import os
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from tiny_agent import TINY  # tests/demo3_agent is on sys.path (pytest prepend import mode)

from demo3_agent import trainer as trainer_module
from demo3_agent.agent import Demo3Agent
from demo3_agent.buffer import EpisodeBuffer
from demo3_agent.config import Demo3Config
from demo3_agent.logger import Logger
from demo3_agent.train import build_parser, main, train
from demo3_agent.trainer import Trainer
from stagegym.dataclass_cli import parse_config
from stagegym.errors import CheckpointError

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


@pytest.mark.parametrize("mode", ["tdmpc2", "demo3"])
def test_a_seed_fixes_the_run_and_a_resume_goes_on_as_it_would_have(tmp_path: Path, mode) -> None:
    """Two runs of a seed train alike to the last digit (random seeding's actions too), and
    one stopped at its checkpoint and resumed trains on as the run without the stop: the
    checkpoint holds the random streams (acting, batches, torch's) and the updates owed."""
    args = [f"--mode={mode}", "--checkpoint-every=100"]
    if mode == "demo3":  # BC seeding, the learned reward, half an update per step
        args += ["--bc-steps=20", "--bc-eval-every=20", "--disc-gate=0", "--utd=0.5",
                 "--seed-steps=100", "--reward-quality-episodes=0"]  # fmt: skip
    whole = _run(tmp_path / "whole", *args, "--steps=300")
    again = _run(tmp_path / "again", *args, "--steps=300")
    stopped = _run(tmp_path / "stopped", *args, "--steps=200")
    _run(tmp_path / "stopped", *args, "--steps=300", "--resume")
    for log in ("train.csv", "eval.csv"):
        assert (again / log).read_bytes() == (whole / log).read_bytes(), log
        assert (stopped / log).read_bytes() == (whole / log).read_bytes(), log


def test_a_run_stopped_in_phase_1_resumes_there(tmp_path: Path, monkeypatch) -> None:
    """Phase 1 checkpoints after each BC evaluation (its best model so far with it): a run
    stopped between two resumes at the last one and ends as the run without the stop."""
    args = ["--mode=demo3", "--bc-steps=60", "--bc-eval-every=20", "--bc-patience=5",
            "--disc-gate=0", "--seed-steps=100", "--reward-quality-episodes=0",
            "--steps=100"]  # fmt: skip
    whole = _run(tmp_path / "whole", *args)
    updates = []
    bc_update = Demo3Agent.bc_update

    def stopped_at_the_50th(self, batch):
        updates.append(1)
        if len(updates) == 50:
            raise KeyboardInterrupt
        return bc_update(self, batch)

    monkeypatch.setattr(Demo3Agent, "bc_update", stopped_at_the_50th)
    argv = [*FAST, f"--run-dir={tmp_path / 'stopped'}", "--run-name=toy", *args]
    assert main(argv) == 130
    state = torch.load(tmp_path / "stopped" / "toy" / "checkpoint.pt", weights_only=True)
    assert state["state"]["bc_progress"]["step"] == 40 and "bc_best_model" in state
    resumed = []

    def counted(self, batch):
        resumed.append(1)
        return bc_update(self, batch)

    monkeypatch.setattr(Demo3Agent, "bc_update", counted)
    stopped = _run(tmp_path / "stopped", *args, "--resume")
    assert len(resumed) == 20  # from BC step 40 on
    for log in ("bc.csv", "train.csv", "eval.csv"):
        assert (stopped / log).read_bytes() == (whole / log).read_bytes(), log
    assert "bc_progress" not in torch.load(stopped / "checkpoint.pt", weights_only=True)["state"]


def test_a_resumed_run_keeps_its_learned_reward_log(tmp_path: Path) -> None:
    """reward.csv (the learned reward's quality at each evaluation) lost every row before
    the checkpoint when a run was resumed."""
    demo3 = ["--mode=demo3", "--bc-steps=20", "--bc-eval-every=20", "--disc-gate=0",
             "--reward-quality-episodes=1"]  # fmt: skip
    run = _run(tmp_path, *demo3, "--steps=200")
    assert _steps(run / "reward.csv") == [100, 200]
    _run(tmp_path, *demo3, "--steps=300", "--resume")
    assert _steps(run / "reward.csv") == [100, 200, 300]


def test_a_run_with_bootstrapped_targets_resumes_with_its_slow_discriminators(
    tmp_path: Path,
) -> None:
    demo3 = ["--mode=demo3", "--bc-steps=20", "--bc-eval-every=20", "--disc-gate=0",
             "--reward-quality-episodes=0", "--disc-bootstrap=true"]  # fmt: skip
    run = _run(tmp_path, *demo3, "--steps=200")
    slow = _slow_discriminators(run)
    assert slow and all(torch.isfinite(v).all() for v in slow.values())
    _run(tmp_path, *demo3, "--steps=300", "--resume")
    assert _curve(run) == [100, 200, 300]
    later = _slow_discriminators(run)
    assert any(not torch.equal(slow[k], later[k]) for k in slow)  # restored, then trained on


def test_only_the_seeding_episodes_lend_negatives_when_asked_and_after_a_resume(
    tmp_path: Path,
) -> None:
    """``disc_negatives="seeding"``: episodes begun after seeding (step 150 here; 100 steps
    each) add only their passing segments to the discriminators' examples, live and when the
    replay is rebuilt on resume; the default keeps every episode's."""
    demo3 = {"mode": "demo3", "bc-steps": 20, "bc-eval-every": 20, "disc-gate": 0,
             "reward-quality-episodes": 0, "steps": 300, "disc-negatives": "seeding"}  # fmt: skip
    cfg = Demo3Config(**_config(tmp_path, **demo3))
    live = Trainer(cfg, tmp_path / "toy", progress=False)
    live.run()
    kinds = [{p for _, p in ep["stage_steps"]} for ep in live.replay._episodes]
    assert len(kinds) == 3 and all(p is True for k in kinds[2:] for p in k)
    assert any(False in k for k in kinds[:2])  # the seeding episodes' failures stay
    resumed = Trainer(cfg, tmp_path / "toy", resume=True, progress=False)
    assert [ep["stage_steps"].keys() for ep in resumed.replay._episodes] == [
        ep["stage_steps"].keys() for ep in live.replay._episodes
    ]
    default = EpisodeBuffer(10**6)
    default.extend(EpisodeBuffer.load_episodes(tmp_path / "toy" / "episodes"))
    assert False in {p for _, p in default._episodes[2]["stage_steps"]}
    assert Demo3Config(task="ToyPickPlace").disc_negatives == "all"
    with pytest.raises(ValueError, match="disc_negatives must be 'all' or 'seeding'"):
        Demo3Config(**{**TINY, "disc_negatives": "late"})
    with pytest.raises(ValueError, match="disc_negatives='seeding' needs disc_balanced"):
        Demo3Config(**{**TINY, "disc_negatives": "seeding", "disc_balanced": False})


def _slow_discriminators(run: Path) -> dict[str, torch.Tensor]:
    state = torch.load(run / "checkpoint.pt", map_location="cpu", weights_only=True)
    return {k: v for k, v in state["agent"]["model"].items()
            if k.startswith("target_discriminators.")}  # fmt: skip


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


def _trainer(tmp_path: Path, *args: str, resume: bool = False) -> Trainer:
    """A built trainer of the tiny run (envs, agent, buffers; nothing run yet)."""
    argv = [*FAST, f"--run-dir={tmp_path}", "--run-name=toy", *args]
    cfg = parse_config(build_parser(), Demo3Config, argv)[0]
    return Trainer(cfg, tmp_path / "toy", resume=resume, progress=False)


class _FullDisk(io.FileIO):
    """A file on a disk that fills after 4 kB: what torch's writer meets on a full disk."""

    written = 0

    def write(self, data) -> int:
        if self.written + len(data) > 4096:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self.written += len(data)
        return super().write(data)


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def test_a_full_disk_at_a_checkpoint_names_it_and_keeps_the_earlier_ones(
    tmp_path: Path, monkeypatch
) -> None:
    """torch.save on a full disk said only "unexpected pos"; now an ENOSPC naming the file."""
    trainer = _trainer(tmp_path, "--steps=300")
    run = trainer.run_dir
    for _ in range(2):  # two episodes, a checkpoint after each (steps 100 and 200)
        trainer.collect_episode()
        trainer.save_checkpoint()
    trainer.collect_episode()  # step 300: its episode is on disk, its checkpoint is not
    kept = {k: v for k, v in _files(run).items() if k.startswith(("checkpoint", "episodes"))}
    episodes = [f"episodes/episode_00000{i}.npz" for i in range(3)]
    assert sorted(kept) == sorted(["checkpoint.pt", "checkpoint.prev.pt", *episodes])
    latest = run / "checkpoint.pt"
    # no room for it: refused before torch writes anything
    usage = shutil.disk_usage(run)
    monkeypatch.setattr(shutil, "disk_usage", lambda path: usage._replace(free=100))
    with pytest.raises(OSError) as info:
        trainer.save_checkpoint()
    assert info.value.errno == errno.ENOSPC
    assert f"No space left on device: {latest} needs about " in str(info.value)
    assert "for the checkpoint at step 300" in str(info.value)
    monkeypatch.undo()
    # room by the estimate, and the disk fills during the write all the same
    monkeypatch.setattr(trainer_module, "open", lambda path, mode: _FullDisk(path, mode),
                        raising=False)  # fmt: skip
    with pytest.raises(OSError) as info:
        trainer.save_checkpoint()
    assert info.value.errno == errno.ENOSPC
    assert info.value.strerror.startswith(
        f"No space left on device: {latest}: writing the checkpoint at step 300 failed ("
    )
    monkeypatch.undo()
    trainer.close()
    after = _files(run)
    assert {k: after[k] for k in kept} == kept  # the checkpoints and episodes as they were
    assert not [p for p in run.rglob("*") if p.name.endswith(".partial")]
    assert torch.load(latest, weights_only=True)["state"]["step"] == 200


def test_a_full_disk_at_a_checkpoint_is_one_line(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.setattr(Trainer, "run", lambda self: self.save_checkpoint())
    usage = shutil.disk_usage(tmp_path)
    monkeypatch.setattr(shutil, "disk_usage", lambda path: usage._replace(free=100))
    assert main([*FAST, f"--run-dir={tmp_path}", "--run-name=toy", "--steps=100"]) == 1
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    checkpoint = tmp_path / "toy" / "checkpoint.pt"
    assert lines[0].startswith(
        f"python -m demo3_agent.train: error: No space left on device: {checkpoint} needs about"
    )
    assert not checkpoint.exists()


def test_ctrl_c_is_one_line_with_the_command_that_resumes(tmp_path: Path, monkeypatch, capsys):
    def interrupted(self):
        raise KeyboardInterrupt

    monkeypatch.setattr(Trainer, "collect_episode", interrupted)
    argv = [*FAST, f"--run-dir={tmp_path}", "--run-name=toy", "--steps=100"]
    assert main(argv) == 130
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    said, command = lines[0].split(" with: ")
    assert said == (
        f"python -m demo3_agent.train: stopped by Ctrl-C; resume the run in {tmp_path / 'toy'}"
    )
    assert shlex.split(command) == ["python", "-m", "demo3_agent.train", *argv, "--resume"]
    assert not (tmp_path / "toy" / "run.lock").exists()  # the folder is free to resume


def test_sigint_stops_the_trainer_without_a_traceback(tmp_path: Path) -> None:
    run = tmp_path / "toy"
    # a budget it cannot finish before the signal, however fast the machine
    argv = [*FAST, f"--run-dir={tmp_path}", "--run-name=toy", "--steps=1000000"]
    # a shell without job control starts background jobs with SIGINT ignored, and Python
    # keeps an ignored SIGINT ignored: give the trainer the default, as a terminal would
    trainer = subprocess.Popen(
        [sys.executable, "-m", "demo3_agent.train", *argv],
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.monotonic() + 300  # a loaded 2-core machine starts torch slowly
    while not (run / "episodes").is_dir() and trainer.poll() is None:
        assert time.monotonic() < deadline, "the trainer never started"
        time.sleep(0.1)
    trainer.send_signal(signal.SIGINT)
    _, err = trainer.communicate(timeout=300)
    assert trainer.returncode == 130, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("python -m demo3_agent.train: stopped by Ctrl-C; resume the run")
    assert lines[0].endswith(f"{shlex.join(argv)} --resume")


def test_an_episode_write_stopped_by_ctrl_c_leaves_no_file_and_prints_nothing(
    tmp_path: Path, monkeypatch
) -> None:
    """Ctrl-C while an episode file is being compressed: no file, and no "Exception
    ignored" traceback later from numpy's zip writer when it is collected."""
    unraisable: list = []
    monkeypatch.setattr(sys, "unraisablehook", unraisable.append)
    real, calls = np.lib.format.write_array, []

    def interrupted(*args, **kwargs):  # Ctrl-C on the second array
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(np.lib.format, "write_array", interrupted)
    obs, action = {"state": np.zeros((5, 3), np.float32)}, np.zeros((4, 1), np.float32)
    episode = {"obs": obs, "action": action, "reward": np.zeros(4, np.float32)}
    try:
        EpisodeBuffer.save_episode(tmp_path, 0, episode)
    except KeyboardInterrupt:
        pass
    else:
        pytest.fail("the write was not interrupted")
    gc.collect()
    assert unraisable == [] and os.listdir(tmp_path) == []


def test_resume_with_no_run_there_says_so_and_starts_one(tmp_path: Path, monkeypatch, capsys):
    monkeypatch.setattr(Trainer, "run", Trainer.finish)  # the start is the point, not the run
    argv = [*FAST, f"--run-dir={tmp_path}", "--run-name=toy", "--steps=100", "--resume"]
    assert main(argv) == 0
    assert capsys.readouterr().err.strip().splitlines() == [
        f"python -m demo3_agent.train: warning: --resume: no run in {tmp_path / 'toy'} to "
        "resume (no checkpoint); starting a new one"
    ]
    assert (tmp_path / "toy" / "config.json").exists()
