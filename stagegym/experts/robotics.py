"""Scripted experts for the Gymnasium-Robotics tasks, from privileged simulator state.

Gymnasium-Robotics ships no scripted controllers; these are ours. Both read poses from the
simulator (never from the images) and work in any ``obs_mode``.

- FetchPickAndPlace (:class:`FetchPickAndPlaceExpert`): a phase machine over gripper
  waypoints, the action a proportional step towards the waypoint: above the block, down
  around it, close until both fingers touch it, lift, carry to the goal, hold there.
- FrankaKitchen (:class:`FrankaKitchenExpert`): a phase machine over end-effector
  waypoints (position and hand orientation) per subtask, turned into joint velocities by
  damped least squares on the ``end_effector`` site's Jacobian: grasp the microwave handle
  and pull the door round its hinge, lift the kettle by its handle onto the top burner,
  push the light switch's lever to the left, push the slide cabinet's handle to the right.

Measured success (50 seeded episodes each): see ``benchmarks/bench_experts_mujoco.py``.

Example:
    >>> from stagegym.experts import get_expert
    >>> get_expert("StageGym/FetchPickAndPlace-v0").name
    'robotics-scripted'
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar, NamedTuple

import numpy as np

from stagegym.core import StageEnv
from stagegym.experts import register_expert
from stagegym.experts._geometry import axis_angle
from stagegym.experts.phases import Phase, PhaseMachine

__all__ = ["FetchPickAndPlaceExpert", "FrankaKitchenExpert"]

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


def _frame(x: tuple[float, ...], y: tuple[float, ...], z: tuple[float, ...]) -> np.ndarray:
    return np.column_stack([x, y, z]).astype(np.float64)


#: hand orientations, as the ``end_effector`` site's axes in world coordinates (y: the axis
#: the fingers close along, z: where the hand points). Forward: pointing away from the robot
#: base (+y), fingers closing sideways; down: pointing at the floor, fingers closing along +y.
_FORWARD = _frame((0, 0, 1), (1, 0, 0), (0, 1, 0))
_DOWN = _frame((-1, 0, 0), (0, 1, 0), (0, 0, -1))
_X, _Y, _Z = np.eye(3)


class _Command(NamedTuple):
    """One agent step's end-effector goal."""

    position: np.ndarray
    rotation: np.ndarray
    fingers: float
    #: largest end-effector move commanded in one step (m); ``None``: the expert's default
    speed: float | None = None


class FrankaKitchenExpert:
    """Microwave, kettle, light switch, slide cabinet, in that order (see the module
    docstring), from privileged simulator state.

    Each subtask is a few phases of a :class:`~stagegym.experts.phases.PhaseMachine`:
    reach a waypoint (within a tolerance, or give up after a step budget so that a blocked
    hand never stalls the episode), or hold a goal that follows the simulation (the door's
    handle) until a test on the state passes. The microwave is pulled past FrankaKitchen's
    threshold (hinge -0.6 rad of the -0.75 goal; complete below -0.45); the kettle is lifted
    by its handle from above, so that the fingers push on the handle rather than hold it by
    friction, and set down 0.11 m short of its goal (y 0.64 of 0.75: well inside the 0.3
    threshold, and the arm is not at full stretch there); the light switch's lever and the
    slide cabinet's handle are pushed with closed fingers. The whole episode fits in the
    280-step horizon with some 15 steps to spare, and every subtask stays complete to the
    end (the test is on the current state).

    Joint velocities: damped least squares on the site's 6-D Jacobian (the seven arm
    joints), a joint at its limit dropped from the solve when the step would push it
    further, and a small pull towards mid-range in the null space. The command is turned
    into FrankaKitchen's action, a target velocity integrated from the observed (noisy) joint
    positions into a position target, with the position servo's gravity sag added (bias
    force over its gain), so that the arm goes where the solve says.

    Example (one 280-step episode, state only, about ten seconds):
        >>> import gymnasium as gym, stagegym
        >>> from stagegym.episodes import run_episode
        >>> env = gym.make(  # doctest: +SKIP
        ...     "StageGym/FrankaKitchen-v0", obs_mode="state", cameras=()
        ... )
        >>> result = run_episode(env, FrankaKitchenExpert(), seed=0)  # doctest: +SKIP
        >>> result.success, result.max_stage, result.length  # doctest: +SKIP
        (True, 4, 280)
    """

    name = "robotics-scripted"
    env_kwargs: ClassVar[dict[str, Any]] = {}
    #: FrankaKitchen's joint position change per step and unit action (2 rad/s x 0.08 s)
    action_scale: ClassVar[float] = 2.0 * 0.08
    #: commanded joint step per solved step: more than 1 because the heavily damped servos
    #: cover only part of a position-target step within one agent step
    gain: ClassVar[float] = 1.8
    damping: ClassVar[float] = 0.05
    #: largest end-effector move (m) and rotation (rad, per axis) commanded in one step
    speed: ClassVar[float] = 0.08
    turn: ClassVar[float] = 0.3
    #: a joint this close to its range's end (rad) is held there by the solve
    limit_margin: ClassVar[float] = 0.03
    #: null-space pull towards the middle of each joint's range, per step
    posture_gain: ClassVar[float] = 0.05
    #: how far ahead of the door's handle the pulling hand aims (rad about the hinge)
    door_lead: ClassVar[float] = -0.45
    #: hinge angle (rad) at which the door is let go
    door_open: ClassVar[float] = -0.6
    #: where the kettle is set down (its body origin; FrankaKitchen's goal is y 0.75)
    kettle_goal: ClassVar[tuple[float, float, float]] = (-0.23, 0.64, 1.62)

    def reset(self, env: StageEnv) -> None:
        """Read the subtasks' handles from the reset state and start at the microwave."""
        raw: Any = env
        self._model, self._data = raw.model, raw.data
        self._robot = raw.sim_env.robot_env
        self._site = self._model.site("end_effector").id
        self._hinge = self._data.xanchor[self._model.joint("microwave").id].copy()
        self._door = self._model.joint("microwave").qposadr[0]
        self._machine = PhaseMachine(self._plan())

    @property
    def phase(self) -> str:
        """The current phase's name, e.g. ``"kettle_carry"``."""
        return self._machine.name

    # ------------------------------------------------------------------ geometry
    def _site_position(self, name: str) -> np.ndarray:
        return self._data.site_xpos[self._model.site(name).id].copy()

    def _hand(self) -> np.ndarray:
        return self._data.site_xpos[self._site].copy()

    def _door_target(self) -> np.ndarray:
        """The handle's current position turned ``door_lead`` further about the hinge."""
        c, s = np.cos(self.door_lead), np.sin(self.door_lead)
        turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return self._hinge + turn @ (self._site_position("microhandle_site") - self._hinge)

    # ------------------------------------------------------------------ phases
    def _reach(
        self,
        name: str,
        point: np.ndarray,
        rotation: np.ndarray,
        fingers: float,
        tol: float = 0.015,
        budget: int = 60,
        speed: float | None = None,
    ) -> Phase:
        """Go to ``point``; done within ``tol`` (m) of it or after ``budget`` steps."""
        command = _Command(np.asarray(point, np.float64), rotation, fingers, speed)

        def step(hand: np.ndarray) -> tuple[_Command, bool]:
            near = np.linalg.norm(hand - command.position) < tol
            return command, bool(near) or self._machine.t >= budget

        return Phase(name, step)

    def _follow(
        self,
        name: str,
        point: Callable[[], np.ndarray],
        rotation: np.ndarray,
        fingers: float,
        done: Callable[[], bool],
    ) -> Phase:
        """Aim at ``point()``, recomputed every step, until ``done()``."""
        return Phase(name, lambda hand: (_Command(point(), rotation, fingers), done()))

    def _hold_for(
        self,
        name: str,
        point: Callable[[], np.ndarray],
        rotation: np.ndarray,
        fingers: float,
        steps: int,
    ) -> Phase:
        """Aim at ``point()`` for ``steps`` steps."""
        return self._follow(name, point, rotation, fingers, lambda: self._machine.t >= steps)

    def _plan(self) -> list[Phase]:
        handle = self._site_position("microhandle_site")
        kettle = self._site_position("kettle_site")  # the middle of the kettle's handle
        # the kettle's handle where the kettle stands at its goal
        body = self._model.joint("kettle").qposadr[0]
        kettle_goal = np.asarray(self.kettle_goal) + kettle - self._data.qpos[body : body + 3]
        light = self._site_position("light_site")  # the lever's tip
        slide = self._site_position("slide_site")  # the middle of the door's handle
        door = self._door
        fwd, down = _FORWARD, _DOWN
        return [
            # microwave: the vertical handle bar between the fingers, then round the hinge
            self._reach("microwave_approach", handle - 0.12 * _Y, fwd, OPEN, tol=0.02),
            self._reach("microwave_grasp", handle + 0.01 * _Y, fwd, OPEN, 0.012, budget=10),
            self._hold_for("microwave_close", lambda: handle + 0.01 * _Y, fwd, CLOSE, 3),
            self._follow(
                "microwave_pull",
                self._door_target,
                fwd,
                CLOSE,
                lambda: self._data.qpos[door] < self.door_open or self._machine.t > 45,
            ),
            self._hold_for("microwave_release", self._hand, fwd, OPEN, 4),
            self._hold_for("microwave_retreat", lambda: self._hand() - 0.1 * _Y, fwd, OPEN, 4),
            # kettle: its handle bar (along x) between fingers closing along y, from above
            self._reach("kettle_approach", kettle + 0.12 * _Z, down, OPEN, tol=0.02),
            self._reach("kettle_grasp", kettle, down, OPEN, 0.012, budget=15),
            self._hold_for("kettle_close", lambda: kettle, down, CLOSE, 5),
            self._reach("kettle_lift", kettle + 0.05 * _Z, down, CLOSE, budget=15),
            # slowly, so that the hanging kettle does not swing back on its handle
            self._reach("kettle_carry", kettle_goal + 0.05 * _Z, down, CLOSE, 0.03, 45, 0.02),
            self._reach("kettle_lower", kettle_goal + 0.01 * _Z, down, CLOSE, 0.015, 6, 0.02),
            self._hold_for("kettle_release", lambda: kettle_goal, down, OPEN, 4),
            self._reach("kettle_rise", kettle_goal + 0.06 * _Z, down, OPEN, 0.02, 6, 0.03),
            self._reach(
                "kettle_retreat", kettle_goal - 0.12 * _Y + 0.12 * _Z, down, OPEN, 0.03, budget=15
            ),
            # light switch: the lever turns about a vertical axis to its left; push its tip
            self._reach(
                "light_approach", light + np.array([0.05, -0.1, 0.0]), fwd, CLOSE, tol=0.02
            ),
            self._reach("light_contact", light + 0.05 * _X, fwd, CLOSE, 0.01, 20, 0.04),
            self._reach("light_push", light - 0.15 * _X, fwd, CLOSE, 0.02, budget=20),
            self._reach(
                "light_retreat", light + np.array([-0.12, -0.1, 0.0]), fwd, CLOSE, 0.03, 10
            ),
            # slide cabinet: push the door's handle to the right
            self._reach(
                "slide_approach", slide + np.array([-0.07, -0.1, 0.0]), fwd, CLOSE, tol=0.03
            ),
            self._reach("slide_contact", slide - 0.06 * _X, fwd, CLOSE, budget=15),
            self._reach("slide_push", slide + 0.15 * _X, fwd, CLOSE, 0.02, budget=25),
            self._follow("hold", self._hand, fwd, OPEN, lambda: False),
        ]

    # ------------------------------------------------------------------ control
    def _joint_step(self, command: _Command) -> np.ndarray:
        """Arm joint step (rad) towards ``command`` by damped least squares."""
        import mujoco

        model, data = self._model, self._data
        jacp = np.zeros((3, model.nv))
        jacr = np.zeros((3, model.nv))
        mujoco.mj_jacSite(model, data, jacp, jacr, self._site)
        jac = np.vstack([jacp[:, :7], jacr[:, :7]])
        rotation = data.site_xmat[self._site].reshape(3, 3)
        error = np.concatenate(
            [command.position - self._hand(), axis_angle(command.rotation @ rotation.T)]
        )
        speed = command.speed or self.speed
        distance = np.linalg.norm(error[:3])
        if distance > speed:
            error[:3] *= speed / distance
        error[3:] = np.clip(error[3:], -self.turn, self.turn)

        q = data.qpos[:7]
        low, high = model.jnt_range[:7].T
        free = np.ones(7, bool)
        for _ in range(3):  # drop the joints the step would push past their limits
            masked = jac * free
            dq = masked.T @ np.linalg.solve(masked @ masked.T + self.damping**2 * np.eye(6), error)
            blocked = free & (
                ((q <= low + self.limit_margin) & (dq < 0))
                | ((q >= high - self.limit_margin) & (dq > 0))
            )
            if not blocked.any():
                break
            free &= ~blocked
        null = np.eye(7) - np.linalg.pinv(masked, rcond=1e-3) @ masked
        return dq + null @ (self.posture_gain * (0.5 * (low + high) - q)) * free

    def act(self, env: StageEnv, obs: dict[str, np.ndarray]) -> np.ndarray:
        """The next joint-velocity action, from the simulator state."""
        command = self._machine.step(self._hand())
        model, data = self._model, self._data
        sag = data.qfrc_bias[:7] / model.actuator_gainprm[:7, 0]
        # FrankaKitchen integrates the command from its noisy observed joint positions
        observed = self._robot._last_robot_qpos[:7]
        target = data.qpos[:7] + self.gain * self._joint_step(command) + sag
        action = np.empty(9, np.float32)
        action[:7] = np.clip((target - observed) / self.action_scale, -1.0, 1.0)
        action[7:] = command.fingers
        return action


register_expert("StageGym/FrankaKitchen-v0", FrankaKitchenExpert)
