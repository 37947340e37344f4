"""Session 9's probe: a DEMO3-family checkpoint's planner at narrower MPPI search widths.

Loads a run's ``checkpoint.pt`` and evaluates, on the run's own evaluation seeds, the planner
as the run plans (``mppi_prior_std`` from its config), the policy prior, the planner at each
``--stds`` width around the prior's trajectory (first action on the BC policy's), and the
frozen BC policy. A copy of the run folder is read, so a run still training is left alone::

    python benchmarks/results/pickplace-issue12/probe_prior_std.py \
        runs/sweeps/pickplace/runs/MetaWorldPickPlace-demo3-s1 --stds 0.2,0.05
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import torch

from demo3_agent.evaluate import load_run
from demo3_agent.trainer import evaluate
from stagegym import training


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--stds", default="0.2,0.05", help="comma-separated MPPI prior stds")
    parser.add_argument("--episodes", type=int, default=10)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        for name in ("config.json", "checkpoint.pt"):
            shutil.copy2(args.run_dir / name, Path(tmp) / name)
        cfg, agent, state, _ = load_run(tmp)
    env = training.make_env(cfg)
    seed = training.eval_seed(cfg)
    print(f"{args.run_dir.name} at step {state['step']}, {args.episodes} episodes from seed {seed}")

    def report(label: str, plan: bool = True) -> None:
        start = time.perf_counter()
        result = evaluate(agent, env, args.episodes, seed, plan=plan)
        seconds = time.perf_counter() - start
        print(
            f"  {label:34s} success {result['success_rate']:.1f}  "
            f"max stage {result['max_stage']:.2f}  ({seconds:.0f} s)",
            flush=True,
        )

    as_run = cfg.mppi_prior_std
    report(f"planner as run (prior std {as_run})")
    report("policy prior", plan=False)
    for std in (float(s) for s in args.stds.split(",")):
        agent.cfg.mppi_prior_std = std
        report(f"planner, prior std {std}")
    agent.cfg.mppi_prior_std = as_run
    if agent.bc_model is not None:
        trained, agent.model = agent.model, agent.bc_model
        report("BC policy", plan=False)
        agent.model = trained
    env.close()


if __name__ == "__main__":
    main()
