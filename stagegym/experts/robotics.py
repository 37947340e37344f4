"""Scripted experts for the Gymnasium-Robotics tasks, from privileged simulator state.

Gymnasium-Robotics ships no scripted controllers; these are ours. Both read poses from the
simulator (never from the images) and work in any ``obs_mode``.

- FetchPickAndPlace (:class:`FetchPickAndPlaceExpert`): a phase machine over gripper
  waypoints, the action a proportional step towards the waypoint: above the block, down
  around it, close until both fingers touch it, lift, carry to the goal, hold there.
- FrankaKitchen (:class:`FrankaKitchenExpert`): end-effector waypoints per subtask,
  turned into joint velocities by damped least squares on the ``end_effector`` site's
  Jacobian (position and a fixed hand orientation).

Measured success (50 seeded episodes each): see ``benchmarks/bench_experts_mujoco.py``.

Example:
    >>> from stagegym.experts import get_expert
    >>> get_expert("StageGym/FetchPickAndPlace-v0").name
    'robotics-scripted'
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from stagegym.core import StageEnv
from stagegym.experts import register_expert

__all__ = ["FetchPickAndPlaceExpert"]

OPEN, CLOSE = 1.0, -1.0


class FetchPickAndPlaceExpert:
    """Pick the block and hold it at the goal (see the module docstring).

    Example (state only, a second):
        >>> import gymnasium as gym, stagegym
        >>> env = gym.make(  # doctest: +SKIP
        ...     "StageGym/FetchPickAndPlace-v0", obs_mode="state", cameras=()
        ... )
        >>> expert = FetchPickAndPlaceExpert()
        >>> obs, info = env.reset(seed=0)  # doctest: +SKIP
        >>> expert.reset(env.unwrapped)  # doctest: +SKIP
        >>> for _ in range(60):  # doctest: +SKIP
        ...     obs, r, term, trunc, info = env.step(expert.act(env.unwrapped, obs))
        >>> info["success"], info["max_stage"]  # doctest: +SKIP
        (True, 3)
    """

    name = "robotics-scripted"
    env_kwargs: ClassVar[dict[str, Any]] = {}
    #: action per metre of error (Fetch moves its mocap 5 cm per unit action)
    gain: ClassVar[float] = 12.0
    #: height above the block of the approach waypoint
    approach: ClassVar[float] = 0.06
    #: grip steps after both fingers touch, before lifting
    settle: ClassVar[int] = 2

    def reset(self, env: StageEnv) -> None:
        self.phase = 0
        self.timer = 0

    def _step(self, grip: np.ndarray, target: np.ndarray, fingers: float) -> np.ndarray:
        action = np.zeros(4, np.float32)
        action[:3] = np.clip(self.gain * (target - grip), -1.0, 1.0)
        action[3] = fingers
        return action

    def act(self, env: StageEnv, obs: dict[str, np.ndarray]) -> np.ndarray:
        raw: Any = env
        state = raw._obs
        grip, block, goal = state[0:3], state[3:6], raw.goal
        if self.phase == 0:  # above the block, fingers open
            target = block + np.array([0.0, 0.0, self.approach])
            if np.linalg.norm(target - grip) < 0.015:
                self.phase = 1
            return self._step(grip, target, OPEN)
        if self.phase == 1:  # down around it
            if np.linalg.norm(block - grip) < 0.01:
                self.phase = 2
            return self._step(grip, block, OPEN)
        if self.phase == 2:  # close until both fingers touch, then a little more
            if raw.is_grasped():
                self.timer += 1
            if self.timer > self.settle:
                self.phase = 3
            return self._step(grip, block, CLOSE)
        # carry to the goal, then hold it there (success is not sticky)
        if not raw.is_grasped() and np.linalg.norm(block - grip) > 0.02:
            self.phase, self.timer = 0, 0  # dropped: start over
            return self._step(grip, grip, OPEN)
        return self._step(grip, goal + (grip - block), CLOSE)


register_expert("StageGym/FetchPickAndPlace-v0", FetchPickAndPlaceExpert)
