"""The report on synthetic results.json files (written with write_results)."""

from __future__ import annotations

import csv
import json

import pytest

from stagegym.cli import main
from stagegym.evaluation import write_results
from stagegym.harness.report import summarize, write_report
from stagegym.harness.stats import bootstrap_ci, wilson_ci

TASK = "StageGym/ToyPickPlace-v0"


def _point(step: int, successes: list[int], max_stage: float = 1.0) -> dict:
    return {"step": step, "success_rate": sum(successes) / len(successes),
            "max_stage": max_stage, "return": 10.0 * max_stage, "successes": successes}  # fmt: skip


def _run(sweep, name, method, seed, curve, *, budget=300, hours=2.0, harness_method=None):
    run_dir = sweep / "runs" / name
    steps = curve[-1]["step"] if curve else 0
    write_results(run_dir, {"task": TASK, "method": method, "seed": seed, "steps": steps,
                            "budget": budget, "complete": steps >= budget, "curve": curve,
                            "final": curve[-1] if curve else None, "hours_per_100k": hours,
                            "device": "cpu"})  # fmt: skip
    if harness_method:
        (run_dir / "harness.json").write_text(json.dumps({"method": harness_method}))


@pytest.fixture
def sweep(tmp_path):
    # sac: 3 seeds; seed 3 is still running (no step 300) and evaluated once off-schedule
    for seed, rates in [(1, [0, 1, 1]), (2, [0, 0, 1]), (3, [1, 1])]:
        curve = [_point(100 * (i + 1), [r, r, 1 - r, r], max_stage=1 + r)
                 for i, r in enumerate(rates)]  # fmt: skip
        if seed == 3:
            curve.insert(1, _point(150, [1, 1, 1, 1]))
        _run(tmp_path, f"ToyPickPlace-sac-s{seed}", "sac", seed, curve, hours=seed)
    # one tdmpc2 seed: results.json says its mode, harness.json the harness's name
    _run(tmp_path, "ToyPickPlace-tdmpc2-s1", "tdmpc2", 1,
         [_point(100, [0] * 10), _point(300, [1] * 5 + [0] * 5)],
         harness_method="tdmpc2")  # fmt: skip
    (tmp_path / "sweep.json").write_text(
        json.dumps({"methods": ["tdmpc2", "sac"], "tasks": ["ToyPickPlace"], "seeds": [1, 2, 3, 4]})
    )
    return tmp_path


def test_rows_align_on_shared_steps_with_the_right_interval(sweep) -> None:
    summary = summarize(sweep)
    sac = [r for r in summary.rows if r.method == "sac"]
    assert [r.step for r in sac] == [100, 200]  # step 150 and 300 are not in every seed
    final = sac[-1]
    assert final.final and final.seeds == 3 and final.seeds_complete == 2
    assert final.seeds_total == 4  # sweep.json planned 4 seeds
    rates = [0.75, 0.25, 0.75]  # the seeds' success rates at step 200
    assert final.success_mean == pytest.approx(sum(rates) / 3)
    assert (final.ci_low, final.ci_high) == pytest.approx(bootstrap_ci(rates))
    assert final.ci_method == "bootstrap over seeds"
    assert final.hours_per_100k == pytest.approx(2.0)
    assert final.max_stage_mean == pytest.approx((2 + 1 + 2) / 3)
    tdmpc2 = [r for r in summary.rows if r.method == "tdmpc2"]
    assert [r.step for r in tdmpc2] == [100, 300] and tdmpc2[-1].ci_method == "Wilson over episodes"
    assert (tdmpc2[-1].ci_low, tdmpc2[-1].ci_high) == pytest.approx(wilson_ci(5, 10))
    assert [r.method for r in summary.final_rows] == ["tdmpc2", "sac"]


def test_report_files(sweep, capsys) -> None:
    assert main(["harness", "report", str(sweep), "--width", "200"]) == 0
    out = capsys.readouterr().out
    assert "sweep summary" in out and "2/4" in out and "Wilson over episodes" in out
    with open(sweep / "summary.csv") as f:
        rows = list(csv.DictReader(f))
    assert [(r["method"], r["step"], r["final"]) for r in rows] == [
        ("tdmpc2", "100", "False"), ("tdmpc2", "300", "True"),
        ("sac", "100", "False"), ("sac", "200", "True")]  # fmt: skip
    assert rows[1]["success_mean"] == "0.5000" and rows[1]["ci_low"] == "0.2366"
    assert rows[3]["seeds_total"] == "4" and rows[3]["seeds_complete"] == "2"
    md = (sweep / "summary.md").read_text()
    assert "| sac | ToyPickPlace | 2/4 | 200 | 0.58 |" in md and "bootstrap" in md
    png = sweep / "success_ToyPickPlace.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(sweep.glob("*.tmp")) and not list(sweep.glob("*.partial"))


def test_prior_bc_and_every_seed_in_the_report(tmp_path) -> None:
    # a planning method: the prior's success beside the planner's, and its BC policy's
    seeds = [([0.2, 0.6, 0.8], [0.1, 0.3, 0.5], 0.4), ([0.6, 0.2, 0.8], [0.2, 0.2, 0.4], 0.5)]
    for seed, (rates, prior, bc) in enumerate(seeds, 1):
        curve = [{**_point(1000 * (i + 1), [1] * round(10 * r) + [0] * round(10 - 10 * r)),
                  "pi_success_rate": p, "pi_max_stage": 2 * p}
                 for i, (r, p) in enumerate(zip(rates, prior, strict=True))]  # fmt: skip
        _run(tmp_path, f"ToyPickPlace-demo3_x-s{seed}", "demo3", seed, curve, budget=3000,
             harness_method="demo3@x")  # fmt: skip
        results = json.loads(
            (tmp_path / f"runs/ToyPickPlace-demo3_x-s{seed}/results.json").read_text()
        )
        bc_eval = {"success_rate": bc, "max_stage": 3 * bc}
        write_results(
            tmp_path / f"runs/ToyPickPlace-demo3_x-s{seed}", {**results, "bc_eval": bc_eval}
        )
    summary = write_report(tmp_path, show=False, plots=False)
    final = summary.final_rows[0]
    assert final.method == "demo3@x" and final.step == 3000
    assert final.prior_mean == pytest.approx(0.45) and final.bc_mean == pytest.approx(0.45)
    md = (tmp_path / "summary.md").read_text()
    assert "| demo3@x | ToyPickPlace | 2/2 | 3000 | 0.80 |" in md
    # seed 1 is at or above its BC (0.4) from 2k on, seed 2 (BC 0.5) only from 3k
    assert "| demo3@x s1 | 0.2 (0.1) | 0.6 (0.3) | 0.8 (0.5) | 0.4 | 2000 |" in md
    assert "| demo3@x s2 | 0.6 (0.2) | 0.2 (0.2) | 0.8 (0.4) | 0.5 | 3000 |" in md
    # then the same seeds' highest stage (of ToyPickPlace's 2), the prior's and BC's beside it
    assert "### ToyPickPlace: highest stage, every seed" in md and "(of 2)" in md
    assert "| demo3@x s1 | 1.0 (0.2) | 1.0 (0.6) | 1.0 (1.0) | 1.2 |" in md


def test_planned_runs_without_results_and_bad_files(tmp_path) -> None:
    (tmp_path / "sweep.json").write_text(json.dumps(
        {"methods": ["ppo"], "tasks": ["ToyPickPlace"], "seeds": "1-2"}))  # fmt: skip
    (tmp_path / "runs/broken").mkdir(parents=True)
    (tmp_path / "runs/broken/results.json").write_text("{not json")
    summary = write_report(tmp_path, show=False)
    (row,) = summary.rows
    assert (row.method, row.step, row.seeds_total, row.seeds_complete) == ("ppo", None, 2, 0)
    assert "not valid JSON" in summary.notes[0]
    line = "| ppo | ToyPickPlace | 0/2 | - | - | - | no evaluation yet | - | - | - | - |"
    assert line in (tmp_path / "summary.md").read_text()  # no nan in the table
    assert not (tmp_path / "success_ToyPickPlace.png").exists()
    with pytest.raises(FileNotFoundError, match="no sweep folder"):
        write_report(tmp_path / "missing")
