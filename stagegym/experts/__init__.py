"""Scripted experts that generate the shipped demonstrations.

An expert drives a StageGym env from privileged state (``env.unwrapped``) or plans from it.
Each backend module (``toy``, ``maniskill``, ``metaworld``, ``robosuite``,
``robotics``) registers its experts
with :func:`register_expert`; :func:`get_expert` looks one up by task id and imports the
backend module only then.

Example:
    >>> import gymnasium as gym, stagegym
    >>> from stagegym.experts import get_expert
    >>> env = gym.make("StageGym/ToyPickPlace-v0", obs_mode="state", cameras=())
    >>> expert = get_expert("StageGym/ToyPickPlace-v0")
    >>> obs, info = env.reset(seed=3)
    >>> expert.reset(env.unwrapped)
    >>> for _ in range(100):
    ...     obs, r, term, trunc, info = env.step(expert.act(env.unwrapped, obs))
    >>> info["success"]
    True
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import numpy as np

from stagegym.core import StageEnv
from stagegym.specs import get_spec

__all__ = ["Expert", "expert_ids", "get_expert", "register_expert"]


@runtime_checkable
class Expert(Protocol):
    """What demo generation needs from an expert."""

    #: recorded as the demo file's ``source`` attribute, e.g. ``"maniskill-motionplanner"``
    name: str
    #: extra ``gym.make`` kwargs the expert needs (e.g. ``{"obs_mode": "state"}``)
    env_kwargs: dict[str, Any]

    def reset(self, env: StageEnv) -> None:
        """Called right after ``env.reset(seed=...)``; may plan the whole episode."""

    def act(self, env: StageEnv, obs: dict[str, np.ndarray]) -> np.ndarray:
        """The next action in ``env.action_space``."""


_FACTORIES: dict[str, Callable[[], Expert]] = {}
#: backend -> module that registers its experts on import
_BACKEND_MODULES = {
    "builtin": "stagegym.experts.toy",
    "maniskill": "stagegym.experts.maniskill",
    "metaworld": "stagegym.experts.metaworld",
    "robosuite": "stagegym.experts.robosuite",
    "robotics": "stagegym.experts.robotics",
}


def register_expert(task: str, factory: Callable[[], Expert]) -> None:
    """Register ``factory`` (a no-argument callable returning an :class:`Expert`) for a task."""
    _FACTORIES[get_spec(task).id] = factory


def get_expert(task: str) -> Expert:
    """A fresh expert for ``task`` (id or name); raises ``LookupError`` if none exists."""
    spec = get_spec(task)
    if spec.id not in _FACTORIES:
        importlib.import_module(_BACKEND_MODULES[spec.backend])
    if spec.id not in _FACTORIES:
        raise LookupError(f"No expert registered for {spec.id}")
    return _FACTORIES[spec.id]()


def expert_ids() -> list[str]:
    """Task ids with a registered expert (imports every backend's expert module)."""
    for module in _BACKEND_MODULES.values():
        try:
            importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name is None or not module.startswith(exc.name):
                raise
    return sorted(_FACTORIES)
