"""Expert for the built-in :class:`~stagegym.envs.toy.ToyPickPlace` task."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from stagegym.core import StageEnv
from stagegym.envs.toy import toy_expert_action
from stagegym.experts import register_expert

__all__ = ["ToyExpert"]


class ToyExpert:
    """Move to the block, close, carry it to the goal, hold it there."""

    name = "toy-scripted"
    env_kwargs: ClassVar[dict[str, Any]] = {}

    def reset(self, env: StageEnv) -> None:
        pass

    def act(self, env: StageEnv, obs: dict[str, np.ndarray]) -> np.ndarray:
        return toy_expert_action(env)  # type: ignore[arg-type]


register_expert("StageGym/ToyPickPlace-v0", ToyExpert)
