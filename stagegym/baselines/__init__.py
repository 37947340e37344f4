"""Stable-baselines3 baselines (SAC, PPO) on any StageGym task (the ``baselines`` extra).

Optionally on the learned dense stage reward of
:class:`~stagegym.wrappers.DiscriminatorRewardWrapper`, and (SAC) with the task's demos in
the replay buffer at a fixed share of each batch, RLPD-style
(:class:`~stagegym.baselines.buffers.DemoMixReplayBuffer`, ``--demos-in-buffer true``).
Runs write the suite's shared ``results.json`` (:mod:`stagegym.evaluation`), so the
benchmark harness compares them with DEMO3. Command line:
``python -m stagegym.baselines.train --algo sac --task PickPlace ...``.

Importing this package stays light: :func:`train` imports torch and SB3 when first used.

Example:
    >>> from stagegym.baselines import BaselineConfig
    >>> BaselineConfig(algo="ppo", learned_reward=True, task="ToyPickPlace").method
    'ppo+reward'
"""

from __future__ import annotations

from typing import Any

from stagegym.baselines.config import ALGOS, BaselineConfig

__all__ = ["ALGOS", "BaselineConfig", "train"]


def train(cfg: BaselineConfig, resume: bool = False, progress: bool = True) -> dict[str, Any]:
    """Train a baseline; see :func:`stagegym.baselines.train.train` (imports torch and SB3)."""
    from stagegym.baselines.train import train as _train

    return _train(cfg, resume=resume, progress=progress)
