"""Experts for the Meta-World tasks: Meta-World's shipped scripted policies, adapted.

Each task's expert runs the policy ``metaworld.policies`` ships for it on Meta-World's own
39-dim observation (read from the env, so the expert works in any ``obs_mode``). Adapted to
our version of the tasks:

- Action repeat 2: the policies' proportional gains (``p`` = 10-25, 1 cm per unit per
  simulator step) stay stable when each action is applied twice, so actions are used as
  they come; halving them to keep the per-step gain slows the policies past their own
  timing thresholds (measured: 0 % success on the stick tasks).
- Success is not sticky in Meta-World (stick-push pushes the thermos past the goal,
  pick-place lets go): once the task's success flag holds, the expert stops moving and keeps
  its grip, so episodes end in success.
- stick-pull: the shipped policy drags the hand towards a point 5 cm before the goal and
  often leaves the thermos more than 12 cm from it, or levers the stick out of the handle
  (75 % success on our seeds). In the pulling phase ours moves the hand by the handle's
  remaining x-y offset to the goal at constant height, with the policy's own grip.

Measured success (50 seeded episodes each): see ``benchmarks/bench_experts_mujoco.py``.

Example:
    >>> from stagegym.experts import get_expert
    >>> get_expert("StageGym/MetaWorldPickPlace-v0").name
    'metaworld-scripted-policy'
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from stagegym.core import StageEnv
from stagegym.experts import register_expert
from stagegym.specs import TASKS

__all__ = ["MetaWorldExpert"]

_PULL_GAIN = 10.0  # proportional gain of the stick-pull pulling phase (per unit action)


class MetaWorldExpert:
    """Meta-World's scripted policy for one task, adapted as the module docstring says.

    Example (state only, a few seconds):
        >>> import gymnasium as gym, stagegym
        >>> env = gym.make("StageGym/MetaWorldPickPlace-v0", obs_mode="state", cameras=())
        >>> expert = MetaWorldExpert("pick-place-v3")
        >>> obs, info = env.reset(seed=0)
        >>> expert.reset(env.unwrapped)
        >>> for _ in range(60):
        ...     obs, r, term, trunc, info = env.step(expert.act(env.unwrapped, obs))
        >>> info["success"], info["max_stage"]
        (True, 2)
    """

    name = "metaworld-scripted-policy"
    env_kwargs: ClassVar[dict[str, Any]] = {}

    def __init__(self, backend_id: str) -> None:
        from metaworld.policies import ENV_POLICY_MAP

        self.backend_id = backend_id
        self._policy = ENV_POLICY_MAP[backend_id]()

    def reset(self, env: StageEnv) -> None:
        pass  # the shipped policies are stateless

    def act(self, env: StageEnv, obs: dict[str, np.ndarray]) -> np.ndarray:
        state = env.sim_observation  # type: ignore[attr-defined]
        action = np.clip(self._policy.get_action(state), -1.0, 1.0).astype(np.float32)
        if self.backend_id == "stick-pull-v3":
            action = self._pull(state, action)
        if env.evaluate()["success"]:
            action[:3] = 0.0  # hold: success can drop if the object moves on
        return action

    @staticmethod
    def _pull(state: np.ndarray, action: np.ndarray) -> np.ndarray:
        stick, handle, goal = state[4:7], state[11:14], state[-3:]
        # the shipped policy's own test for "stick is in the handle, now pull"
        if abs(stick[0] - handle[0]) <= 0.04:
            offset = np.zeros(3)
            offset[:2] = goal[:2] - handle[:2]
            action[:3] = np.clip(_PULL_GAIN * offset, -1.0, 1.0)
        return action


def _factory(backend_id: str):
    return lambda: MetaWorldExpert(backend_id)


for _spec in TASKS.values():
    if _spec.backend == "metaworld":
        register_expert(_spec.id, _factory(_spec.backend_id))
