"""Experts for the built-in tasks: :class:`~stagegym.envs.toy.ToyPickPlace` and
:class:`~stagegym.envs.toy_stack.ToyStack`."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from stagegym.core import StageEnv
from stagegym.envs.toy import toy_expert_action
from stagegym.envs.toy_stack import toy_stack_expert_action
from stagegym.experts import register_expert

__all__ = ["ToyExpert", "ToyStackExpert"]


class ToyExpert:
    """Move to the block, close, carry it to the goal, hold it there."""

    name = "toy-scripted"
    env_kwargs: ClassVar[dict[str, Any]] = {}

    def reset(self, env: StageEnv) -> None:
        pass

    def act(self, env: StageEnv, obs: dict[str, np.ndarray]) -> np.ndarray:
        return toy_expert_action(env)  # type: ignore[arg-type]


class ToyStackExpert:
    """Move to block A, close, carry it until its centre is on B's, open, stay still."""

    name = "toy-stack-scripted"
    env_kwargs: ClassVar[dict[str, Any]] = {}

    def reset(self, env: StageEnv) -> None:
        pass

    def act(self, env: StageEnv, obs: dict[str, np.ndarray]) -> np.ndarray:
        return toy_stack_expert_action(env)  # type: ignore[arg-type]


register_expert("StageGym/ToyPickPlace-v0", ToyExpert)
register_expert("StageGym/ToyStack-v0", ToyStackExpert)
