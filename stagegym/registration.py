"""Registers every task of :data:`stagegym.specs.TASKS` with Gymnasium.

Registration imports no simulator: each entry point is a ``module:Class`` string that
Gymnasium resolves only when the task is made.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from stagegym.specs import TASKS, get_spec

__all__ = ["make", "register_all", "registered_ids"]


def register_all() -> None:
    """Register all StageGym ids (idempotent)."""
    for spec in TASKS.values():
        if spec.id in gym.registry:
            continue
        # max_episode_steps mirrors the env's own horizon so that tools reading
        # env.spec.max_episode_steps see it; the env truncates by itself as well.
        gym.register(id=spec.id, entry_point=spec.entry_point, max_episode_steps=spec.horizon)


def registered_ids() -> list[str]:
    """The StageGym ids currently in Gymnasium's registry, in table order."""
    return [i for i in TASKS if i in gym.registry]


def make(id: str, **kwargs: Any) -> gym.Env:
    """``gym.make`` with StageGym's own error for unknown ids (it lists the closest ids).

    Also accepts a bare task name (``make("PickPlace")``).

    Example:
        >>> import stagegym
        >>> stagegym.make("ToyPickPlace").spec.id
        'StageGym/ToyPickPlace-v0'
    """
    return gym.make(get_spec(id).id, **kwargs)
