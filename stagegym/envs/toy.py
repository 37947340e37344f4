"""The built-in task: a 2-stage pick-and-place in the plane, numpy physics and rendering.

It needs no simulator and steps thousands of times a second, so wrappers, demo tools and
agents can be tested in seconds. It is a test and first-run aid, not a benchmark task.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from stagegym.core import StageEnv
from stagegym.specs import TASKS

__all__ = ["ToyPickPlace", "pixel_grid", "toy_expert_action"]

_STEP = 0.05  # metres per control step at full action
_GRASP_RADIUS = 0.1
_GOAL_RADIUS = 0.1
_HAND_VIEW = 0.6  # half-width of the hand camera's window


class ToyPickPlace(StageEnv):
    """A point gripper moves a block to a goal disc in the unit square.

    **Task Description:** a point gripper (blue) must grasp a block (red) and carry it to a
    goal disc (green). Action: ``(dx, dy, grip)`` in [-1, 1]; ``grip > 0`` closes the
    gripper, which holds the block while it is within 0.1 of the gripper.

    **Randomizations:** gripper, block and goal positions are uniform in [-0.8, 0.8]^2, the
    block at least 0.3 from the goal and from the gripper.

    **Success Conditions:** the block is within 0.1 of the goal centre.

    **Stages:** (1) ``block_grasped``: the gripper is closed and holds the block;
    (2) ``success``. ``stage_progress()``: minus the gripper-block distance before the grasp,
    minus the block-goal distance after it.

    Cameras: ``top`` (the whole square, y up) and ``hand`` (a window of half-width 0.6
    centred on the gripper). The goal is visible in ``top``, so there is no ``goal`` key.
    ``proprio`` = gripper position (2), last displacement (2), gripper closure (1).
    ``state`` = proprio + block position (2) + goal position (2) + grasp flag (1).

    Example:
        >>> import gymnasium as gym, stagegym
        >>> env = gym.make("StageGym/ToyPickPlace-v0")
        >>> obs, info = env.reset(seed=1)
        >>> total = 0.0
        >>> for _ in range(100):
        ...     obs, r, term, trunc, info = env.step(toy_expert_action(env.unwrapped))
        ...     total += r
        >>> info["success"], info["max_stage"], trunc
        (True, 2, True)
    """

    task = TASKS["StageGym/ToyPickPlace-v0"]

    def _sim_build(self) -> None:
        self._gripper = np.zeros(2)
        self._velocity = np.zeros(2)
        self._closed = 0.0
        self._block = np.zeros(2)
        self._goal = np.zeros(2)
        self._held = False
        self._grid_x, self._grid_y = pixel_grid(self.image_size)

    def _sim_reset(self, seed: int, options: dict[str, Any]) -> None:
        rng = np.random.default_rng(seed)
        self._goal = rng.uniform(-0.8, 0.8, 2)
        while True:
            self._block = rng.uniform(-0.8, 0.8, 2)
            if np.linalg.norm(self._block - self._goal) > 0.3:
                break
        while True:
            self._gripper = rng.uniform(-0.8, 0.8, 2)
            if np.linalg.norm(self._gripper - self._block) > 0.3:
                break
        self._velocity = np.zeros(2)
        self._closed = 0.0
        self._held = False

    def _sim_step(self, action: np.ndarray) -> None:
        previous = self._gripper.copy()
        self._gripper = np.clip(self._gripper + _STEP * action[:2], -1.0, 1.0)
        self._velocity = self._gripper - previous
        closing = action[2] > 0
        if closing and not self._held:
            self._held = bool(np.linalg.norm(self._block - self._gripper) < _GRASP_RADIUS)
        elif not closing:
            self._held = False
        self._closed = 1.0 if closing else 0.0
        if self._held:
            self._block = self._block + self._velocity

    def _sim_evaluate(self) -> Mapping[str, bool]:
        return {
            "block_grasped": self._held,
            "success": bool(np.linalg.norm(self._block - self._goal) < _GOAL_RADIUS),
        }

    def _sim_dense_reward(self) -> float:
        if self._sim_evaluate()["success"]:
            return 3.0
        reach = 1.0 - np.tanh(5.0 * np.linalg.norm(self._gripper - self._block))
        place = 1.0 - np.tanh(5.0 * np.linalg.norm(self._block - self._goal))
        return float(reach + (1.0 + place if self._held else 0.0))

    def _sim_stage_progress(self, stage: int) -> float:
        if stage == 0:
            return -float(np.linalg.norm(self._gripper - self._block))
        return -float(np.linalg.norm(self._block - self._goal))

    def _sim_proprio(self) -> np.ndarray:
        return np.concatenate([self._gripper, self._velocity, [self._closed]])

    def _sim_proprio_dim(self) -> int:
        return 5

    def _sim_privileged_state(self) -> np.ndarray:
        return np.concatenate([self._sim_proprio(), self._block, self._goal, [float(self._held)]])

    def _sim_state_dim(self) -> int:
        return 10

    def _sim_get_state(self) -> np.ndarray:
        return self._sim_privileged_state().astype(np.float64)

    def _sim_set_state(self, state: np.ndarray) -> None:
        self._gripper = state[0:2].copy()
        self._velocity = state[2:4].copy()
        self._closed = float(state[4])
        self._block = state[5:7].copy()
        self._goal = state[7:9].copy()
        self._held = bool(state[9] > 0.5)

    def _sim_render_cameras(self) -> Mapping[str, np.ndarray]:
        images = {}
        for cam in self.cameras:
            if cam == "top":
                images[cam] = self._draw(np.zeros(2), 1.0)
            else:
                images[cam] = self._draw(self._gripper, _HAND_VIEW)
        return images

    def _sim_render_front(self) -> np.ndarray:
        return self._draw(np.zeros(2), 1.0)

    def _draw(self, centre: np.ndarray, half_width: float) -> np.ndarray:
        x = centre[0] + self._grid_x * half_width
        y = centre[1] + self._grid_y * half_width
        img = np.full((*x.shape, 3), 235, np.uint8)
        img[(np.abs(x) > 1.0) | (np.abs(y) > 1.0)] = (90, 90, 90)  # outside the table
        goal = np.hypot(x - self._goal[0], y - self._goal[1])
        img[goal < _GOAL_RADIUS] = (60, 190, 80)
        block = np.maximum(np.abs(x - self._block[0]), np.abs(y - self._block[1]))
        img[block < 0.06] = (210, 40, 40)
        hand = np.hypot(x - self._gripper[0], y - self._gripper[1])
        img[hand < 0.05] = (20, 20, 120) if self._closed else (60, 90, 230)
        return img


def pixel_grid(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The world ``(x, y)`` of each pixel centre of an ``n x n`` camera spanning ``[-1, 1]^2``,
    row 0 at the top (the built-in tasks draw their scenes on it).

    Example:
        >>> x, y = pixel_grid(2)
        >>> x.tolist(), y.tolist()
        ([[-0.5, 0.5], [-0.5, 0.5]], [[0.5, 0.5], [-0.5, -0.5]])
    """
    centres = (np.arange(n) + 0.5) / n * 2.0 - 1.0
    x, y = np.meshgrid(centres, -centres)
    return x, y


def toy_expert_action(env: ToyPickPlace) -> np.ndarray:
    """A scripted expert for :class:`ToyPickPlace` from privileged state (~100 % success)."""
    target = env._goal if env._held else env._block
    delta = (target - env._gripper) / (_STEP * env.action_repeat)  # land on it, not past
    move = np.clip(delta, -1.0, 1.0)
    near = np.linalg.norm(env._block - env._gripper) < _GRASP_RADIUS * 0.5
    grip = 1.0 if (env._held or near) else -1.0
    if env._held and np.linalg.norm(env._block - env._goal) < _GOAL_RADIUS * 0.3:
        move = np.zeros(2)
    return np.array([move[0], move[1], grip], dtype=np.float32)
