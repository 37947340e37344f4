"""How well the learned stage reward tracks progress, per task, stage and seed.

For each task: the held-out rollouts of :mod:`stagegym.reward.quality` (the scripted expert
with random actions at rates 0 / 0.3 / 0.6 / 0.9, state observations), scored by

- ``fitted``: a :class:`~stagegym.wrappers.DiscriminatorRewardWrapper` learner fitted from
  the task's shipped demos plus 24 noisy-expert episodes and 2,000 gradient steps, once per
  seed (``stagegym reward quality TASK --seed S``);
- ``run``: the discriminators of each DEMO3 run folder given with ``--runs``;
- ``untrained``: fresh discriminators (the floor); ``dense``: the simulator's dense reward
  (the ceiling).

Writes ``quality.json`` (every figure) and ``summary.md`` (per task and stage, the mean over
seeds with the range) to ``--out``, and prints the table.

Run: ``python benchmarks/reward_quality.py [--tasks ToyPickPlace MetaWorldPickPlace PickPlace]
[--seeds 1 2 3] [--runs RUN_DIR ...] [--out DIR]``.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import subprocess
import time
from collections import defaultdict
from datetime import date
from pathlib import Path
from typing import Any

import numpy as np
import torch

import stagegym
from stagegym.reward.cli import parse_setting, quality_table
from stagegym.reward.quality import METRICS, heldout_rollouts

#: the aims per stage: pooled and time-partialled within-episode Spearman, AUC
AIMS = {"pooled_rho": 0.6, "within_rho": 0.3, "auc": 0.85}


def _stat(values: list[float]) -> str:
    finite = [v for v in values if not math.isnan(v)]
    if not finite:
        return "-"
    if len(finite) == 1:
        return f"{finite[0]:+.2f}"
    return f"{np.mean(finite):+.2f} [{min(finite):+.2f}, {max(finite):+.2f}]"


def summary(results: dict[str, Any]) -> str:
    """Markdown: per task, scorer and stage, each metric's mean over seeds [min, max]."""
    lines = ["| task | scorer | stage | n | " + " | ".join(METRICS) + " |",
             "|---|---|---|---|" + "---|" * len(METRICS)]  # fmt: skip
    for task, tables in results["tasks"].items():
        by_scorer: dict[str, dict[int, dict[str, list[float]]]] = defaultdict(
            lambda: defaultdict(lambda: defaultdict(list))
        )
        for table in tables:
            for name, quality in table["rows"].items():
                kind = "run" if name.startswith("run@") else name
                for row in quality["stages"]:
                    for metric in METRICS:
                        by_scorer[kind][row["stage"]][metric].append(row[metric])
        for kind, stages in by_scorer.items():
            for stage, metrics in sorted(stages.items()):
                n = len(metrics[METRICS[0]])
                cells = " | ".join(_stat(metrics[m]) for m in METRICS)
                lines.append(f"| {task} | {kind} | {stage} | {n} | {cells} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=["ToyPickPlace"])
    parser.add_argument("--seeds", nargs="+", type=int, default=[1])
    parser.add_argument("--runs", nargs="*", default=[], help="DEMO3 run folders to score")
    parser.add_argument("--episodes", type=int, default=15, help="held-out per noise rate")
    parser.add_argument("--out", default=None, help="folder for quality.json and summary.md")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a RewardConfig field of the fitted learner (repeatable)",
    )
    parser.add_argument("--train-episodes", type=int, default=24)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    started = time.time()
    commit = subprocess.run(["git", "describe", "--always", "--dirty"], capture_output=True,
                            text=True, check=False).stdout.strip()  # fmt: skip
    results: dict[str, Any] = {"tasks": {}, "runs": args.runs, "settings": args.set,
                               "train_episodes": args.train_episodes}  # fmt: skip
    for task in args.tasks:
        spec = stagegym.get_spec(task)
        held = heldout_rollouts(spec.id, episodes=args.episodes, progress=False)
        settings = dict(parse_setting(text) for text in args.set)
        tables = [
            quality_table(
                spec.id,
                seed=seed,
                heldout=held,
                progress=False,
                config=settings,
                train_episodes=args.train_episodes,
            )
            for seed in args.seeds
        ]
        for run in args.runs:
            config = json.loads((Path(run) / "config.json").read_text())
            if stagegym.get_spec(config["task"]).id == spec.id:
                table = quality_table(spec.id, run=run, heldout=held, progress=False)
                table["run"] = str(run)
                tables.append(table)
        results["tasks"][spec.name] = tables
        print(f"{spec.name}: done at {time.time() - started:.0f} s", flush=True)
    text = summary(results)
    print(text)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        results["meta"] = {"date": date.today().isoformat(), "commit": commit,
                           "machine": f"{platform.node()} {platform.processor()}",
                           "seconds": round(time.time() - started)}  # fmt: skip
        (out / "quality.json").write_text(json.dumps(results, indent=1, default=float))
        (out / "summary.md").write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
