"""Per scorer and stage, the mean [min, max] over seeds of the pooled and time-partialled
within-episode Spearman and the AUC, from ``stagegym reward quality ... --json`` files:
``python seed_table.py FILE ...`` prints a markdown table (the untrained floor: the mean over
the files that have it)."""

import json
import sys
from collections import defaultdict

import numpy as np

FIGURES = ("pooled_rho", "within_rho", "auc")


def cell(values: list[float]) -> str:
    values = [v for v in values if v is not None and not np.isnan(v)]
    if not values:
        return "-"
    if len(values) == 1:
        return f"{values[0]:+.2f}"
    return f"{np.mean(values):+.2f} [{min(values):+.2f}, {max(values):+.2f}]"


def main(paths: list[str]) -> None:
    figures: dict[tuple[str, int], dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for path in paths:
        with open(path) as f:
            rows = json.load(f)["rows"]
        for scorer, row in rows.items():
            name = "run" if scorer.startswith("run@") else scorer
            for stage in row["stages"]:
                for key in FIGURES:
                    figures[name, stage["stage"]][key].append(stage.get(key))
    print("| scorer | stage | pooled rho | within rho | AUC |")
    print("|---|---|---|---|---|")
    for (name, stage), values in sorted(figures.items()):
        if name == "dense":
            continue
        print(f"| {name} | {stage} | " + " | ".join(cell(values[k]) for k in FIGURES) + " |")


if __name__ == "__main__":
    main(sys.argv[1:])
