"""``stagegym harness rename``: real runs relabelled after a default change, swapped in one
call, refused when a move is impossible, and resumed under their new names."""

from __future__ import annotations

import json

import pytest

from stagegym.cli import main
from stagegym.errors import HarnessError
from stagegym.evaluation import read_results
from stagegym.harness.rename import rename_runs
from stagegym.harness.report import summarize
from stagegym.harness.runner import run_sweep
from stagegym.harness.spec import SweepSpec
from stagegym.runlock import RunLock

TINY = ("--obs state --model-size 1M --latent-dim 32 --mlp-dim 64 --enc-dim 32 --num-q 2 "
        "--batch-size 32 --num-samples 32 --num-elites 8 --num-pi-trajs 4 --iterations 1 "
        "--horizon 3 --seed-steps 50 --device cpu --save-video false")  # fmt: skip


def _spec_file(tmp_path, steps: int):
    spec = {"methods": ["tdmpc2", "tdmpc2@same"], "tasks": ["ToyPickPlace"], "seeds": [1],
            "steps": steps, "eval_every": 100, "eval_episodes": 1, "jobs": 2,
            "sweep_dir": str(tmp_path / "sweep"),
            # the variant's flag repeats the base's value: the same run under two labels
            "extra_args": {"tdmpc2": TINY, "tdmpc2@same": "--num-q 2"}}  # fmt: skip
    path = tmp_path / "sweep.json"
    path.write_text(json.dumps(spec))
    return path


def test_rename_swaps_labels_and_the_runs_resume_under_them(tmp_path, capsys) -> None:
    spec_file = _spec_file(tmp_path, 100)
    spec = SweepSpec.from_file(spec_file)
    assert [o.status for o in run_sweep(spec, progress=False)] == ["done", "done"]
    runs = tmp_path / "sweep" / "runs"
    base, same = runs / "ToyPickPlace-tdmpc2-s1", runs / "ToyPickPlace-tdmpc2_same-s1"
    (base / "marker").write_text("made as tdmpc2")
    (same / "marker").write_text("made as tdmpc2@same")

    swap = ["ToyPickPlace-tdmpc2-s1=tdmpc2@same", "ToyPickPlace-tdmpc2_same-s1=tdmpc2"]
    rc = main(["harness", "rename", "--spec", str(spec_file), *swap])
    assert rc == 0
    assert "ToyPickPlace-tdmpc2-s1 -> ToyPickPlace-tdmpc2_same-s1" in capsys.readouterr().out
    assert (same / "marker").read_text() == "made as tdmpc2"
    assert (base / "marker").read_text() == "made as tdmpc2@same"
    record = json.loads((same / "harness.json").read_text())
    assert record["method"] == "tdmpc2@same"
    assert record["renamed"][-1]["from"] == "ToyPickPlace-tdmpc2-s1"
    assert record["renamed"][-1]["method"] == "tdmpc2"
    assert "ToyPickPlace-tdmpc2_same-s1" in record["command"]
    assert not list(runs.glob(".renaming-*"))
    assert set(summarize(tmp_path / "sweep").runs) == {
        ("tdmpc2", "ToyPickPlace"),
        ("tdmpc2@same", "ToyPickPlace"),
    }

    # a raised budget resumes both under their new names (the trainer checks the config)
    spec = SweepSpec.from_file(_spec_file(tmp_path, 200))
    assert [o.status for o in run_sweep(spec, progress=False)] == ["done", "done"]
    for run in (base, same):
        first, second = (run / "log.txt").read_text().split("=== ")[1:]
        assert f"--run-name {run.name} " not in first  # made under the other name
        assert f"--run-name {run.name} " in second and " --resume " in second
        assert read_results(run)["steps"] == 200


@pytest.mark.parametrize(
    ("moves", "message"),
    [
        ({"ToyPickPlace-tdmpc2-s9": "tdmpc2@same"}, "no run folder"),
        ({"ToyPickPlace-tdmpc2-s1": "tdmpc2@other"}, "plans no 'tdmpc2@other' run"),
        ({"ToyPickPlace-tdmpc2-s1": "tdmpc2@same"}, "is not renamed itself"),
    ],
)
def test_rename_refuses_an_impossible_move_before_moving_anything(tmp_path, moves, message) -> None:
    runs = _two_runs(tmp_path)
    spec = SweepSpec.from_file(_spec_file(tmp_path, 100))
    before = sorted(p.name for p in runs.iterdir())
    with pytest.raises(HarnessError, match=message):
        rename_runs(spec, moves)
    assert sorted(p.name for p in runs.iterdir()) == before


def test_rename_refuses_a_run_a_trainer_holds(tmp_path) -> None:
    runs = _two_runs(tmp_path)
    spec = SweepSpec.from_file(_spec_file(tmp_path, 100))
    swap = {"ToyPickPlace-tdmpc2-s1": "tdmpc2@same", "ToyPickPlace-tdmpc2_same-s1": "tdmpc2"}
    held = "cannot rename ToyPickPlace-tdmpc2_same-s1: .* is in use"
    with RunLock(runs / "ToyPickPlace-tdmpc2_same-s1"), pytest.raises(HarnessError, match=held):
        rename_runs(spec, swap)
    assert sorted(p.name for p in runs.iterdir()) == sorted(swap)
    rename_runs(spec, swap)  # released: the swap goes through
    record = json.loads((runs / "ToyPickPlace-tdmpc2-s1" / "harness.json").read_text())
    assert record["method"] == "tdmpc2"
    assert record["renamed"][0]["from"] == "ToyPickPlace-tdmpc2_same-s1"


def _two_runs(tmp_path):
    runs = tmp_path / "sweep" / "runs"
    for name, method in (("ToyPickPlace-tdmpc2-s1", "tdmpc2"),
                         ("ToyPickPlace-tdmpc2_same-s1", "tdmpc2@same")):  # fmt: skip
        (runs / name).mkdir(parents=True)
        (runs / name / "harness.json").write_text(
            json.dumps(
                {"method": method, "task": "StageGym/ToyPickPlace-v0", "seed": 1, "command": []}
            )
        )
    return runs
