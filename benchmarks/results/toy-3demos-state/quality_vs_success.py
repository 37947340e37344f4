"""Does a DEMO3 run's in-run learned-reward quality predict its success? Reads the committed
curves (each run's eval.csv and reward.csv) of the DEMO3 runs here, plain and with neighbour
targets, and prints per run the mean success and quality over the evaluations from 3k on,
then their rank correlations across runs and across evaluation points.

    python benchmarks/results/toy-3demos-state/quality_vs_success.py
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

HERE = Path(__file__).parent
FROM_STEP = 3000  # past the seeding, the BC phase and the discriminators' first updates


def _by_step(path: Path) -> dict[int, dict[str, str]]:
    return {int(float(row["step"])): row for row in csv.DictReader(path.open())}


def main() -> None:
    runs, points = [], []
    print(f"{'run':30} {'success':>8} {'final':>6} {'pooled':>7} {'AUC':>5} {'stage 1':>8}")
    for run in sorted(HERE.glob("curves/*demo3*")):
        evals, quality = _by_step(run / "eval.csv"), _by_step(run / "reward.csv")
        steps = sorted(s for s in set(evals) & set(quality) if s >= FROM_STEP)
        success = [float(evals[s]["eval/success_rate"]) for s in steps]
        pooled = [float(quality[s]["reward/quality/pooled_rho"]) for s in steps]
        auc = [float(quality[s]["reward/quality/auc"]) for s in steps]
        stage1 = [float(quality[s]["reward/quality/stage1/pooled_rho"]) for s in steps]
        runs.append((np.mean(success), np.mean(pooled), np.mean(auc), np.mean(stage1)))
        points += list(zip(success, pooled, strict=True))
        print(f"{run.name:30} {runs[-1][0]:8.2f} {success[-1]:6.1f} {runs[-1][1]:+7.2f} "
              f"{runs[-1][2]:5.2f} {runs[-1][3]:+8.2f}")  # fmt: skip
    success, pooled, auc, stage1 = zip(*runs, strict=True)
    for name, values in (("pooled Spearman", pooled), ("AUC", auc), ("stage 1", stage1)):
        rho, p = spearmanr(success, values)
        print(f"across {len(runs)} runs, mean success vs mean {name}: {rho:+.2f} (p {p:.2f})")
    rho, p = spearmanr(*zip(*points, strict=True))
    print(
        f"across {len(points)} evaluation points, success vs pooled Spearman: {rho:+.2f} "
        f"(p {p:.2f})"
    )


if __name__ == "__main__":
    main()
