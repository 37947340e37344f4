"""How well a finished run's learned term ranks progress on the states its own planner
reaches, beside the held-out expert rollouts its evaluations score it on.

For each run folder: :func:`stagegym.reward.cli.planner_quality` (what `stagegym reward
quality TASK --run RUN --planner-episodes N` adds): its checkpoint's agent plans
``--episodes`` fresh episodes (reset seeds 8,000,000 on, seen by no run) in the task with
its dense reward, and the term the reward targets read is scored on the states reached as
held-out rollouts are scored (per stage the pooled and time-partialled within-episode
Spearman against the dense reward, and the AUC for "this segment passes"), beside the
task's own progress measure on the same states. Printed per run: those figures, and the
run's last held-out figures from its ``reward.csv``.

    python planner_quality.py RUN_DIR [RUN_DIR ...] [--episodes 10]
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import torch

from demo3_agent.evaluate import load_run
from stagegym.reward.cli import planner_quality

FIGURES = (("pooled_rho", "+.2f"), ("within_rho", "+.2f"), ("auc", ".2f"))


def _line(stages: list[dict]) -> str:
    return " | ".join(" / ".join(f"{s[k]:{fmt}}" for k, fmt in FIGURES) for s in stages)


def _heldout_line(run_dir: Path, num_stages: int) -> str:
    path = run_dir / "reward.csv"
    if not path.exists():
        return "-"
    with path.open() as f:
        last = list(csv.DictReader(f))[-1]
    stages = [
        {k: float(last[f"reward/quality/stage{i}/{k}"]) for k, _ in FIGURES}
        for i in range(num_stages)
    ]
    return _line(stages)


def probe(run_dir: Path, episodes: int) -> str:
    cfg, agent, state, _ = load_run(run_dir)
    table = planner_quality(cfg, agent, episodes)
    reached = table["highest_stage"]
    return (
        f"{run_dir.name} (step {state['step']}; {table['successes']}/{episodes} successes, "
        f"highest stage {reached:.1f})\n"
        f"  term on its planner's states:  {_line(table['rows']['run']['stages'])}\n"
        f"  progress on the same states:   {_line(table['rows']['progress']['stages'])}\n"
        f"  term on the held-out rollouts: {_heldout_line(run_dir, agent.num_stages)}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--episodes", type=int, default=10)
    args = parser.parse_args()
    torch.set_num_threads(1)
    for run in args.runs:
        print(probe(run, args.episodes), flush=True)


if __name__ == "__main__":
    main()
