"""SB3 resumes on the built-in task: from a checkpoint older than the logs, from corrupt
checkpoint files (the previous checkpoint takes over) and corrupt JSON files."""

from __future__ import annotations

import csv
import dataclasses
import pickle
import shutil
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from stagegym.baselines.config import BaselineConfig
from stagegym.baselines.train import train
from stagegym.errors import CheckpointError

STEP = "time/total_timesteps"


def _cfg(tmp: Path, **overrides) -> BaselineConfig:
    base = dict(task="ToyPickPlace", obs="state", steps=200, eval_every=100, eval_episodes=1,
                learning_starts=100, batch_size=50, device="cpu", threads=1,
                run_dir=str(tmp), run_name="run")  # fmt: skip
    return BaselineConfig(**{**base, **overrides})


def _log(run: Path) -> list[dict[str, str]]:
    with (run / "progress.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert all(None not in row for row in rows)  # no row longer than the header
    return rows


@pytest.fixture(scope="module")
def done(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A complete 200-step SAC run (evaluated and checkpointed at 100 and 200)."""
    cfg = _cfg(tmp_path_factory.mktemp("sac"))
    train(cfg, progress=False)
    return Path(cfg.run_dir)


def _copy(done: Path, tmp_path: Path) -> Path:
    shutil.copytree(done, tmp_path, dirs_exist_ok=True)
    return tmp_path / "run"


def _checks(results: dict, run: Path, steps: list[int]) -> None:
    assert [p["step"] for p in results["curve"]] == steps and results["complete"]
    logged = [int(float(r[STEP])) for r in _log(run)]
    assert logged == sorted(set(logged)) and logged[-1] == steps[-1]  # strictly increasing
    assert [int(float(r[STEP])) for r in _log(run) if r["eval/return"]] == steps


def test_resume_from_a_checkpoint_older_than_the_log(done: Path, tmp_path: Path) -> None:
    run = _copy(done, tmp_path)
    at_200 = tmp_path / "at_200"
    shutil.copytree(run / "checkpoint", at_200)
    train(_cfg(tmp_path, steps=300), resume=True, progress=False)
    # a kill after the step-300 evaluation was logged and before its checkpoint
    shutil.rmtree(run / "checkpoint")
    shutil.rmtree(run / "checkpoint.prev", ignore_errors=True)
    shutil.copytree(at_200, run / "checkpoint")
    results = train(_cfg(tmp_path, steps=300), resume=True, progress=False)
    _checks(results, run, [100, 200, 300])


@pytest.mark.parametrize("name", ["model.zip", "replay_buffer.pkl", "state.json"])
def test_a_corrupt_checkpoint_falls_back_to_the_previous_one(
    done: Path, tmp_path: Path, name: str
) -> None:
    run = _copy(done, tmp_path)
    path = run / "checkpoint" / name
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.warns(UserWarning, match=rf"checkpoint/{name}.*checkpoint\.prev"):
        results = train(_cfg(tmp_path, steps=300), resume=True, progress=False)
    _checks(results, run, [100, 200, 300])


def test_no_readable_checkpoint_is_an_error_naming_the_files(done: Path, tmp_path: Path) -> None:
    run = _copy(done, tmp_path)
    (run / "checkpoint" / "model.zip").write_bytes(b"")
    (run / "checkpoint.prev").mkdir(exist_ok=True)
    (run / "checkpoint.prev" / "state.json").write_text('{"step": 1')
    with pytest.raises(Exception, match=r"checkpoint/model\.zip") as info:
        train(_cfg(tmp_path, steps=300), resume=True, progress=False)
    assert "checkpoint.prev/state.json" in str(info.value)


class _Payload:
    """What a malicious pickle holds: unpickling it calls ``open(marker, "w")``."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


def test_a_replay_buffer_the_run_did_not_write_is_refused_unopened(
    done: Path, tmp_path: Path
) -> None:
    run = _copy(done, tmp_path)
    marker = tmp_path / "ran"
    for folder in ("checkpoint", "checkpoint.prev"):
        (run / folder / "replay_buffer.pkl").write_bytes(pickle.dumps(_Payload(marker)))
    with pytest.raises(CheckpointError) as info:
        train(_cfg(tmp_path, steps=300), resume=True, progress=False)
    message = str(info.value)
    for folder in ("checkpoint", "checkpoint.prev"):
        assert (
            f"{run / folder / 'replay_buffer.pkl'}: refused: SB3 reads this file by unpickling"
            in message
        )
    assert "differs from the" in message and "digests.json" in message
    assert not marker.exists()


def test_a_checkpoint_without_digests_is_refused(done: Path, tmp_path: Path) -> None:
    run = _copy(done, tmp_path)
    for folder in ("checkpoint", "checkpoint.prev"):
        (run / folder / "digests.json").unlink()
    with pytest.raises(CheckpointError, match=r"checkpoint/model\.zip: refused: .* no digests"):
        train(_cfg(tmp_path, steps=300), resume=True, progress=False)


def test_a_corrupt_config_json_is_named(done: Path, tmp_path: Path) -> None:
    run = _copy(done, tmp_path)
    (run / "config.json").write_text('{"algo": "sac", ')
    with pytest.raises(Exception, match=r"config\.json"):
        train(dataclasses.replace(_cfg(tmp_path), steps=300), resume=True, progress=False)
