"""The phase-1 BC policy of a DEMO3 run on the demos' own initial layouts (seeds 0-9, the
shipped demos' reset seeds) and on the run's evaluation seeds: ``python
bc_on_demo_layouts.py RUN_DIR`` (a run folder whose ``checkpoint.pt`` is the end of phase 1)."""

import sys

import torch

from demo3_agent.evaluate import load_run
from demo3_agent.trainer import evaluate
from stagegym import training


def report(cfg, agent, env, label: str = "") -> None:
    """The BC policy's success and highest stage over 10 episodes from the demos' reset
    seeds 0-9 and from the evaluation seeds."""
    prefix = [label] if label else []
    for name, seed in [("demo seeds 0-9", 0), ("eval seeds", training.eval_seed(cfg))]:
        result = evaluate(agent, env, 10, seed, use_bc=True)
        print(*prefix, name, "success", result["success_rate"], "max_stage", result["max_stage"])


def main(run_dir: str) -> None:
    torch.set_num_threads(1)
    cfg, agent, _, _ = load_run(run_dir, device="cpu")
    report(cfg, agent, training.make_env(cfg))


if __name__ == "__main__":
    main(sys.argv[1])
