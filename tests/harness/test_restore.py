"""``stagegym harness restore``: a results page's committed curves reported again."""

from __future__ import annotations

from pathlib import Path

import pytest

from stagegym.cli import main
from stagegym.errors import HarnessError
from stagegym.harness.restore import restore_runs
from stagegym.harness.spec import SweepSpec

ROOT = Path(__file__).resolve().parents[2]
PAGE = ROOT / "benchmarks" / "results" / "toy-pickplace-state"


def test_a_results_page_reports_again_from_its_curves(tmp_path, capsys) -> None:
    sweep = tmp_path / "toy"
    spec = str(ROOT / "benchmarks" / "sweeps" / "toy.yaml")
    live = sweep / "runs" / "ToyPickPlace-demo3-s1"
    live.mkdir(parents=True)  # a live run wins over its archived copy
    assert main(["harness", "restore", str(PAGE / "curves"), "--spec", spec,
                 "--sweep-dir", str(sweep), "--skip", "ToyPickPlace-sac-s1"]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert "ToyPickPlace-demo3-s1: a live run exists; left out" in out
    archived = sorted(p.name for p in (sweep / "archive").iterdir())
    assert "ToyPickPlace-demo3-s2" in archived and "ToyPickPlace-modem-s1" in archived
    assert "ToyPickPlace-demo3-s1" not in archived and "ToyPickPlace-sac-s1" not in archived
    assert f"restored {len(archived)} run(s) into {sweep / 'archive'}" in out
    assert main(["harness", "report", str(sweep), "--no-plots", "--resamples", "100"]) == 0
    summary = (sweep / "summary.md").read_text()
    assert "| demo3 | ToyPickPlace | 2/" in summary  # seeds 2 and 3, archived


def test_restore_needs_a_curves_folder(tmp_path) -> None:
    spec = SweepSpec(methods=["ppo"], tasks=["ToyPickPlace"], seeds=[1], steps=200,
                     sweep_dir=tmp_path)  # fmt: skip
    with pytest.raises(HarnessError, match="no such folder of committed curves"):
        restore_runs(spec, tmp_path / "nowhere")
