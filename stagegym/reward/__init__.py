"""DEMO3's learned dense stage reward: its maths, its learner and its tools, in one package.

A multi-stage task gives a sparse stage reward ``r_t in {0..N}``; DEMO3 densifies it to
``r_t + beta * tanh(delta_{r_t}(h(o_t)))`` with one discriminator ``delta_k`` per stage,
trained on maximum stage labels ``s_t = max_{t' >= t} r_{t'}``. The modules:

- :mod:`~stagegym.reward.stages`: :func:`max_stage_labels`, :func:`stage_targets` (the
  discriminators' targets), :func:`check_beta`, :data:`MAX_BETA` (numpy only: the demo
  tools use them without importing torch);
- :mod:`~stagegym.reward.discriminators`: :class:`StageDiscriminators`, :func:`dense_reward`,
  :func:`potential_shaped_reward`
  (pure numpy + torch, shared with the DEMO3 agent);
- :mod:`~stagegym.reward.encoders`: :class:`StageEncoder`, the default observation encoder;
- :mod:`~stagegym.reward.config`: :class:`RewardConfig`, the learner's hyperparameters;
- :mod:`~stagegym.reward.data`: :class:`SampleBuffer`, demo loading, :func:`demo_split` and
  :func:`concat_batches` (a batch mixed from demos and online data);
- :mod:`~stagegym.reward.learner`: :class:`StageRewardLearner`, the online learning state
  that :mod:`stagegym.wrappers.discriminator` drives from envs;
- :mod:`~stagegym.reward.quality`: how well a learned reward tracks progress, on held-out
  rollouts against the simulator's dense reward;
- :mod:`~stagegym.reward.plot` and :mod:`~stagegym.reward.cli`: the learned-reward plot,
  ``stagegym reward plot`` and ``stagegym reward quality``.

The names below are imported from their modules on first use, so ``import stagegym.reward``
(and the torch-free :mod:`~stagegym.reward.stages`) does not import torch.

Example:
    >>> import numpy as np
    >>> from stagegym.reward import dense_reward, max_stage_labels
    >>> max_stage_labels(np.array([0, 1, 0, 0, 2, 1]))
    array([2, 2, 2, 2, 2, 1])
    >>> dense_reward(np.array([0, 1, 2]), np.array([0.0, 20.0, -5.0]), num_stages=2).round(3)
    array([0.   , 1.333, 2.   ])
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from stagegym.reward.config import RewardConfig
    from stagegym.reward.data import SampleBuffer, concat_batches, demo_split
    from stagegym.reward.discriminators import (
        StageDiscriminators,
        dense_reward,
        potential_shaped_reward,
    )
    from stagegym.reward.encoders import StageEncoder
    from stagegym.reward.learner import StageRewardLearner
    from stagegym.reward.stages import (
        MAX_BETA,
        check_beta,
        max_stage_labels,
        stage_targets,
        steps_to_next_stage,
    )

__all__ = [
    "MAX_BETA",
    "RewardConfig",
    "SampleBuffer",
    "StageDiscriminators",
    "StageEncoder",
    "StageRewardLearner",
    "check_beta",
    "concat_batches",
    "demo_split",
    "dense_reward",
    "max_stage_labels",
    "potential_shaped_reward",
    "stage_targets",
    "steps_to_next_stage",
]

_HOMES = {
    "MAX_BETA": "stages",
    "RewardConfig": "config",
    "SampleBuffer": "data",
    "StageDiscriminators": "discriminators",
    "StageEncoder": "encoders",
    "StageRewardLearner": "learner",
    "check_beta": "stages",
    "concat_batches": "data",
    "demo_split": "data",
    "dense_reward": "discriminators",
    "max_stage_labels": "stages",
    "potential_shaped_reward": "discriminators",
    "stage_targets": "stages",
    "steps_to_next_stage": "stages",
}


def __getattr__(name: str) -> Any:
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{home}"), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
