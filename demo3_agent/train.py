"""Train DEMO3 (or its ablations) on a StageGym task: ``python -m demo3_agent.train``.

Also ``demo3-train`` and ``stagegym train demo3|tdmpc2|modem``. One flag per
:class:`~demo3_agent.config.Demo3Config` field (its docstring is the help), ``--resume`` and
``--no-progress``; ``--preset smoke|cpu|paper`` sizes the agent and its budget (explicit
flags win over it) and ``demo3-eval`` (:mod:`demo3_agent.evaluate`) evaluates a run. The
run itself is a :class:`~demo3_agent.trainer.Trainer`: phase 1 clones the demos, phase 2
interacts (see :mod:`demo3_agent.trainer`). ``--resume``
continues from the last checkpoint, exactly; one trainer at a time holds the run folder
(:mod:`stagegym.runlock`).

Outputs in ``runs/<name>/``: ``config.json``, ``train.csv``/``eval.csv``/``bc.csv`` and
TensorBoard logs, ``checkpoint.pt``/``checkpoint.prev.pt``, ``episodes/``,
``videos/eval_<step>.mp4``, ``learned_reward_<step>.png``, ``results.json`` and
``success.png`` (success rate vs interactions).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from demo3_agent.config import Demo3Config
from demo3_agent.trainer import Trainer
from stagegym.dataclass_cli import training_parser
from stagegym.runlock import RunLock
from stagegym.training import training_main

__all__ = [
    "build_parser",
    "main",
    "train",
]


def train(cfg: Demo3Config, *, resume: bool = False, progress: bool = True) -> dict[str, Any]:
    """Run both phases in ``run_dir/name``; returns the results summary (also written to
    ``results.json``).

    Raises :class:`~stagegym.runlock.RunLockedError` while another trainer holds the run
    folder, ``FileExistsError`` for an earlier run there without ``resume`` and
    :class:`~stagegym.checkpoints.CheckpointError` when no checkpoint (or an episode file
    it needs) can be read."""
    run_dir = Path(cfg.run_dir) / cfg.name
    with RunLock(run_dir):
        return Trainer(cfg, run_dir, resume=resume, progress=progress).run()


_EPILOG = """\
a run: phase 1 clones the demos (--bc-steps gradient steps, no interaction), phase 2
interacts with the env for the --steps budget.
presets (--preset; a flag given explicitly wins over the preset's value):
  smoke  a tiny agent, 50 BC steps: --steps 300 on ToyPickPlace in about 30 s on a CPU core
  cpu    the `make run` agent (state obs, 1M model at 128 wide, 128 x 3 MPPI, batch 128,
         4000 BC steps): about 10 h per 100k interactions on one CPU core
  paper  the paper's sizes (pixels, 5M model, 512 x 6 MPPI, batch 256, 20000 BC steps):
         the default, a GPU job"""


def build_parser() -> argparse.ArgumentParser:
    """The command line: one ``--flag`` per config field, ``--resume``, ``--no-progress``."""
    parser = training_parser(
        "python -m demo3_agent.train", __doc__.splitlines()[0], Demo3Config, skip=("extra",)
    )
    parser.epilog = _EPILOG
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    return parser


def _prior_and_bc(results: dict[str, Any]) -> str:
    """The summary's DEMO3 part: the final policy prior's success, the phase-1 BC policy's."""
    final, bc = results["final"] or {}, results.get("bc_eval") or {}
    nan = float("nan")
    text = (
        f" (policy prior: success {final.get('pi_success_rate', nan):.2f}; phase-1 BC policy: "
        f"success {bc.get('success_rate', nan):.2f}, max stage {bc.get('max_stage', nan):.2f})"
    )
    quality = final.get("reward_quality")
    if quality:
        text += (
            f"; learned reward on held-out rollouts: Spearman {quality['pooled_rho']:+.2f} "
            f"with the dense reward, AUC {quality['auc']:.2f} (mean over stages)"
        )
    planned = final.get("planner_reward_quality")
    if planned:
        text += (
            f"; on its planner's evaluation states: Spearman {planned['pooled_rho']:+.2f} "
            f"with the task's progress, AUC {planned['auc']:.2f}"
        )
    return text


def main(argv: list[str] | None = None) -> int:
    """The command line; prints a summary of the run (exit status 1 for a run-folder problem)."""
    outputs = (
        "success.png",
        "results.json",
        "videos/",
        "train.csv",
        "eval.csv",
        "bc.csv",
        "reward.csv",
        "tb/",
    )
    return training_main(build_parser(), Demo3Config, train, outputs, _prior_and_bc, argv)


if __name__ == "__main__":
    raise SystemExit(main())
