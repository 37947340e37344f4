"""The second built-in task: a 3-stage block stack in 2.5D, numpy physics and rendering.

Like :mod:`stagegym.envs.toy` it needs no simulator and steps thousands of times a second;
it adds a third stage, a precise placement and a longer horizon (150 agent steps), and a
``stages=`` switch that makes the same task a 1-, 2- or 3-stage one (the stage-granularity
ablation). A test and first-run aid, not a benchmark task.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from stagegym.core import StageEnv
from stagegym.envs.toy import pixel_grid
from stagegym.specs import TASKS

__all__ = ["STAGE_SETS", "ToyStack", "toy_stack_expert_action"]

_STEP = 0.025  # metres per control step at full action
_CLOSE_RATE = 0.25  # gripper closure change per control step (0 open, 1 closed)
_GRASP_RADIUS = 0.08  # the gripper grasps block A within this distance when fully closed
_RELEASE_BELOW = 0.5  # closure under which a held block is let go
_HALF = 0.06  # half-width of a block (square footprint)
_ABOVE_RADIUS = 0.08  # stage 2: A held within this xy distance of B's centre
_STACK_TOLERANCE = 0.02  # success: A resting on B within this xy distance of B's centre
_LIFT = 0.2  # height of a held block (state only: it flies over B)
_HAND_VIEW = 0.6  # half-width of the hand camera's window

#: ``stages=`` -> the stage names the env uses (a subset of the table's, success last)
STAGE_SETS: dict[int, tuple[str, ...]] = {
    1: ("success",),
    2: ("block_a_grasped", "success"),
    3: ("block_a_grasped", "block_a_above_b", "success"),
}


class ToyStack(StageEnv):
    """A point gripper picks block A up and stacks it on block B in the unit square.

    **Task Description:** a point gripper (blue) must grasp block A (red), carry it over
    block B (yellow) and put it down centred on B. Action: ``(dx, dy, grip)`` in [-1, 1],
    0.025 per control step at full action (2 control steps per agent step); ``grip > 0``
    closes the gripper and ``grip <= 0`` opens it, 0.25 of the way per control step. Fully
    closed within 0.08 of A, the gripper holds A (lifted, A follows the gripper and passes
    over B); opened below half, it lets A go. A let go with its centre over B's top
    (``|dx|, |dy| < 0.06``) rests on B, anywhere else it lands on the table, pushed clear of
    B where it would overlap it. B never moves.

    **Randomizations:** B and A uniform in [-0.7, 0.7]^2 with A at least 0.35 from B; the
    gripper uniform in [-0.8, 0.8]^2 at least 0.3 from A; the gripper starts open.

    **Success Conditions:** A is not held, rests on B and its centre is within 0.02 of B's
    centre (xy).

    **Stages:** (1) ``block_a_grasped``: the gripper holds A; (2) ``block_a_above_b``: A is
    held with its centre within 0.08 of B's (xy); (3) ``success``. ``stages=`` picks the
    granularity of the same task: ``3`` (default) all three, ``2`` ``block_a_grasped`` and
    ``success``, ``1`` ``success`` only; ``num_stages``, ``stage_names``, ``info["stage"]``,
    ``info["stage_flags"]`` and the stage reward follow it (``stages=1`` with the default
    ``reward_mode="stages"`` rewards exactly as ``reward_mode="success"`` does at any
    ``stages``). The dense reward and the physics do not depend on it. Anything but 1, 2 or
    3 raises ``ValueError``. ``stage_progress()``: minus the gripper-A distance before the
    grasp, minus the A-B distance (xy) after it. Tools that read the task table
    (``TaskSpec``: demo generation, the shipped demos, DEMO3's trainer) see the 3-stage task.

    Cameras: ``top`` (the whole square, y up; a held A casts a shadow) and ``hand`` (a window
    of half-width 0.6 centred on the gripper). Both blocks are visible in ``top``, so there is
    no ``goal`` key. ``proprio`` = gripper position (2), last displacement (2), gripper
    closure (1). ``state`` = proprio + A's position (x, y, height: 0 on the table, 0.12 on B,
    0.2 held) (3) + B's position (2) + grasp flag (1).

    ``reward_mode="dense"``: reaching A (``1 - tanh(5 d)``, d the gripper-A distance), plus
    while A is held 1 and carrying it to B (``1 - tanh(5 d_AB)``), plus while it is held
    over B 1 and centring it (``1 - tanh(25 d_AB)``): below 5; 6 at success.

    Example:
        >>> import gymnasium as gym, stagegym
        >>> env = gym.make("StageGym/ToyStack-v0")
        >>> obs, info = env.reset(seed=1)
        >>> stages = []
        >>> for _ in range(150):
        ...     obs, r, term, trunc, info = env.step(toy_stack_expert_action(env.unwrapped))
        ...     stages.append(info["stage"])
        >>> sorted(set(stages)), info["success"], trunc
        ([0, 1, 2, 3], True, True)
        >>> gym.make("StageGym/ToyStack-v0", stages=2).unwrapped.stage_names
        ('block_a_grasped', 'success')
    """

    task = TASKS["StageGym/ToyStack-v0"]

    def __init__(self, *, stages: int = 3, **kwargs: Any) -> None:
        if isinstance(stages, bool) or not isinstance(stages, int | np.integer):
            raise ValueError(
                f"{self.task.id}: stages must be 1, 2 or 3 (the stage granularity), got {stages!r}"
            )
        if int(stages) not in STAGE_SETS:
            raise ValueError(
                f"{self.task.id}: stages must be 1, 2 or 3 (the stage granularity), got {stages}"
            )
        super().__init__(**kwargs)
        self.stages = int(stages)
        self.stage_names = STAGE_SETS[self.stages]
        self.num_stages = len(self.stage_names)

    def _sim_build(self) -> None:
        self._gripper = np.zeros(2)
        self._velocity = np.zeros(2)
        self._closure = 0.0
        self._block_a = np.zeros(2)
        self._height_a = 0.0
        self._block_b = np.zeros(2)
        self._held = False
        self._grid_x, self._grid_y = pixel_grid(self.image_size)

    def _sim_reset(self, seed: int, options: dict[str, Any]) -> None:
        rng = np.random.default_rng(seed)
        self._block_b = rng.uniform(-0.7, 0.7, 2)
        while True:
            self._block_a = rng.uniform(-0.7, 0.7, 2)
            if np.linalg.norm(self._block_a - self._block_b) > 0.35:
                break
        while True:
            self._gripper = rng.uniform(-0.8, 0.8, 2)
            if np.linalg.norm(self._gripper - self._block_a) > 0.3:
                break
        self._velocity = np.zeros(2)
        self._closure = 0.0
        self._height_a = 0.0
        self._held = False

    def _sim_step(self, action: np.ndarray) -> None:
        previous = self._gripper.copy()
        self._gripper = np.clip(self._gripper + _STEP * action[:2], -1.0, 1.0)
        self._velocity = self._gripper - previous
        target = 1.0 if action[2] > 0 else 0.0
        self._closure = float(
            np.clip(target, self._closure - _CLOSE_RATE, self._closure + _CLOSE_RATE)
        )
        if self._held:
            self._block_a = self._block_a + self._velocity
            if self._closure < _RELEASE_BELOW:
                self._held = False
                self._drop()
        elif self._closure >= 1.0 and self._distance(self._block_a, self._gripper) < _GRASP_RADIUS:
            self._held = True
            self._height_a = _LIFT

    def _drop(self) -> None:
        """Let A go: onto B when its centre is over B's top, else onto the table beside B."""
        offset = self._block_a - self._block_b
        if np.max(np.abs(offset)) < _HALF:
            self._height_a = 2 * _HALF
            return
        self._height_a = 0.0
        if np.max(np.abs(offset)) < 2 * _HALF:  # overlapping B: it slides off the side
            axis = int(np.argmax(np.abs(offset)))
            self._block_a[axis] = self._block_b[axis] + np.copysign(2 * _HALF, offset[axis])
        self._block_a = np.clip(self._block_a, -1.0, 1.0)

    @staticmethod
    def _distance(a: np.ndarray, b: np.ndarray) -> float:
        return float(np.linalg.norm(a - b))

    def _on_b(self) -> bool:
        return not self._held and self._height_a > _HALF

    def _sim_evaluate(self) -> Mapping[str, bool]:
        d_ab = self._distance(self._block_a, self._block_b)
        return {
            "block_a_grasped": self._held,
            "block_a_above_b": self._held and d_ab < _ABOVE_RADIUS,
            "success": self._on_b() and d_ab < _STACK_TOLERANCE,
        }

    def _sim_dense_reward(self) -> float:
        flags = self._sim_evaluate()
        if flags["success"]:
            return 6.0
        d_ab = self._distance(self._block_a, self._block_b)
        reward = 1.0 - np.tanh(5.0 * self._distance(self._gripper, self._block_a))
        if flags["block_a_grasped"]:
            reward += 1.0 + (1.0 - np.tanh(5.0 * d_ab))
        if flags["block_a_above_b"]:
            reward += 1.0 + (1.0 - np.tanh(25.0 * d_ab))
        return float(reward)

    def _sim_stage_progress(self, stage: int) -> float:
        if self.stage_names[stage] == "block_a_grasped":
            return -self._distance(self._gripper, self._block_a)
        return -self._distance(self._block_a, self._block_b)

    def _sim_proprio(self) -> np.ndarray:
        return np.concatenate([self._gripper, self._velocity, [self._closure]])

    def _sim_proprio_dim(self) -> int:
        return 5

    def _sim_privileged_state(self) -> np.ndarray:
        return np.concatenate(
            [
                self._sim_proprio(),
                self._block_a,
                [self._height_a],
                self._block_b,
                [float(self._held)],
            ]
        )

    def _sim_state_dim(self) -> int:
        return 11

    def _sim_get_state(self) -> np.ndarray:
        return self._sim_privileged_state().astype(np.float64)

    def _sim_set_state(self, state: np.ndarray) -> None:
        self._gripper = state[0:2].copy()
        self._velocity = state[2:4].copy()
        self._closure = float(state[4])
        self._block_a = state[5:7].copy()
        self._height_a = float(state[7])
        self._block_b = state[8:10].copy()
        self._held = bool(state[10] > 0.5)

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
        b = np.maximum(np.abs(x - self._block_b[0]), np.abs(y - self._block_b[1]))
        img[b < _HALF] = (150, 110, 20)  # B's edge
        img[b < _HALF - 0.015] = (235, 185, 40)
        if self._held:  # a lifted block's shadow, down and to the right
            shadow = np.maximum(
                np.abs(x - self._block_a[0] - 0.03), np.abs(y - self._block_a[1] + 0.03)
            )
            img[shadow < _HALF] = (120, 120, 120)
        a = np.maximum(np.abs(x - self._block_a[0]), np.abs(y - self._block_a[1]))
        img[a < _HALF] = (110, 20, 20)  # A's edge
        img[a < _HALF - 0.015] = (210, 40, 40)
        hand = np.hypot(x - self._gripper[0], y - self._gripper[1])
        shade = self._closure
        colour = np.array([60, 90, 230]) * (1 - shade) + np.array([20, 20, 120]) * shade
        img[hand < 0.04] = colour.astype(np.uint8)
        return img


def toy_stack_expert_action(env: ToyStack) -> np.ndarray:
    """A scripted expert for :class:`ToyStack` from privileged state (measured 100/100
    seeds, ``tests/envs/test_toy_stack.py``): go to A, close on it, carry it until its centre
    is on B's, open, then stay open and still."""
    per_step = _STEP * env.action_repeat
    if env._held:
        goal = env._gripper + (env._block_b - env._block_a)  # moves A's centre onto B's
        placed = np.linalg.norm(env._block_a - env._block_b) < _STACK_TOLERANCE * 0.1
        move = np.zeros(2) if placed else np.clip((goal - env._gripper) / per_step, -1.0, 1.0)
        return np.array([move[0], move[1], -1.0 if placed else 1.0], dtype=np.float32)
    if env._on_b() and np.linalg.norm(env._block_a - env._block_b) < _STACK_TOLERANCE:
        return np.array([0.0, 0.0, -1.0], dtype=np.float32)  # done: do not disturb it
    move = np.clip((env._block_a - env._gripper) / per_step, -1.0, 1.0)  # land on it
    near = np.linalg.norm(env._block_a - env._gripper) < _GRASP_RADIUS * 0.5
    return np.array([move[0], move[1], 1.0 if near else -1.0], dtype=np.float32)
