"""The learned term on the planner's own evaluation states, through a run, beside the held-out
figure: does either lead the agent's success? Reads the committed curves of the runs named
(default: the compiled-update DEMO3 runs, whose evaluations log ``reward/planner_quality/...``)
and prints per evaluation the success and both figures, then, over all evaluation points
from 2k on, the rank correlation of each figure with the success at the same point and with
the change of success over the next 2k.

    python benchmarks/results/toy-3demos-state/planner_quality_in_run.py [GLOB]
"""

from __future__ import annotations

import csv
import math
import sys
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

HERE = Path(__file__).parent
FROM_STEP = 2000  # past the seeding, the BC phase and the discriminators' gate
LEAD = 2000  # how far ahead the success change is read


def _by_step(path: Path) -> dict[int, dict[str, str]]:
    return {int(float(row["step"])): row for row in csv.DictReader(path.open())}


def _value(row: dict[str, str], key: str) -> float:
    text = row.get(key, "")
    return float(text) if text not in ("", None) else math.nan


def _cell(value: float) -> str:
    return "     -" if math.isnan(value) else f"{value:+6.2f}"


def main(pattern: str = "curves/*demo3_compiled-update-s*") -> None:
    figures = {
        "held-out 0": "reward/quality/stage0/pooled_rho",
        "held-out 1": "reward/quality/stage1/pooled_rho",
        "planner 0": "reward/planner_quality/stage0/pooled_rho",
        "planner 1": "reward/planner_quality/stage1/pooled_rho",
        "planner AUC 0": "reward/planner_quality/stage0/auc",
    }
    points: list[tuple[float, float, dict[str, float]]] = []  # success, change, figures
    for run in sorted(HERE.glob(pattern)):
        evals, quality = _by_step(run / "eval.csv"), _by_step(run / "reward.csv")
        steps = sorted(set(evals) & set(quality))
        print(f"\n{run.name}")
        print(f"{'step':>6} {'success':>7} {'stage':>5} " + " ".join(f"{n:>13}" for n in figures)
              + f" {'planner states 0 / 1':>21}")  # fmt: skip
        for step in steps:
            success = _value(evals[step], "eval/success_rate")
            row = {name: _value(quality[step], key) for name, key in figures.items()}
            states = [_value(quality[step], f"reward/planner_quality/stage{k}/states")
                      for k in (0, 1)]  # fmt: skip
            shown = " / ".join("-" if math.isnan(s) else f"{s:.0f}" for s in states)
            cells = " ".join(f"{_cell(v):>13}" for v in row.values())
            stage = _value(evals[step], "eval/max_stage")
            print(f"{step:>6} {success:7.1f} {stage:5.1f} {cells} {shown:>21}")
            if step >= FROM_STEP and step + LEAD in evals:
                later = _value(evals[step + LEAD], "eval/success_rate")
                points.append((success, later - success, row))
    print(f"\nover {len(points)} evaluation points from {FROM_STEP} on (Spearman, p):")
    print(f"{'figure':>15} {'success then':>14} {f'change over next {LEAD}':>24}")
    for name in figures:
        pairs = [(s, c, f[name]) for s, c, f in points if not math.isnan(f[name])]
        if len(pairs) < 5:
            print(f"{name:>15} {'-':>14} {'-':>24}  ({len(pairs)} points)")
            continue
        success, change, value = map(np.array, zip(*pairs, strict=True))
        now, later = spearmanr(value, success), spearmanr(value, change)
        print(f"{name:>15} {now.statistic:+7.2f} ({now.pvalue:.2f}) "
              f"{later.statistic:+15.2f} ({later.pvalue:.2f})  ({len(pairs)} points)")  # fmt: skip


if __name__ == "__main__":
    main(*sys.argv[1:2])
