"""Scripted experts for the Gymnasium-Robotics tasks, from privileged simulator state.

Gymnasium-Robotics ships no scripted controllers; these are ours. Both read poses from the
simulator (never from the images) and work in any ``obs_mode``.

- FetchPickAndPlace (:class:`FetchPickAndPlaceExpert`): a phase machine over gripper
  waypoints, the action a proportional step towards the waypoint: above the block, down
  around it, close until both fingers touch it, lift, carry to the goal, hold there.
- FrankaKitchen (:class:`FrankaKitchenExpert`, unfinished and not registered): end-effector
  waypoints per subtask, turned into joint velocities by damped least squares on the
  ``end_effector`` site's Jacobian (position and a fixed hand orientation).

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
from stagegym.experts._geometry import axis_angle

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


def _v(*xyz: float) -> np.ndarray:
    return np.array(xyz, dtype=np.float64)


def _rotz(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class FrankaKitchenExpert:
    """Microwave, kettle, light switch, slide cabinet, in that order (see the module
    docstring). **Unfinished, not registered:** on seed 0 it opens the microwave past
    FrankaKitchen's threshold (hinge -0.45 rad, stage 1, at step ~127), but the door springs
    back to -0.37 when the hand lets go, and pushing the kettle moves it 0.13 m of the
    ~0.25 m its test needs before the arm runs out of reach at burner height; the light
    switch and slide cabinet phases are untested. Each subtask is a list of phases
    ``(target, fingers, done)``: an end-effector target (a function of the simulator
    state), a finger command and a test that ends the phase; the arm follows by damped
    least squares.
    """

    name = "robotics-scripted"
    env_kwargs: ClassVar[dict[str, Any]] = {}
    #: FrankaKitchen's velocity scaling (rad/s per unit action) and step length (s)
    _VEL, _DT = 2.0, 0.08
    damping: ClassVar[float] = 0.05
    #: fraction of the remaining error commanded per step
    gain: ClassVar[float] = 0.6
    max_phase_steps: ClassVar[int] = 40

    def reset(self, env: StageEnv) -> None:
        raw: Any = env
        self._model, self._data = raw.model, raw.data
        self._site = self._model.site("end_effector").id
        self._rot = self._data.site_xmat[self._site].reshape(3, 3).copy()  # hold it
        self._phases = self._plan()
        self.phase = 0
        self.timer = 0
        self._fingers = OPEN

    # ------------------------------------------------------------------ geometry
    def _ee(self) -> np.ndarray:
        return self._data.site_xpos[self._site].copy()

    def _site_pos(self, name: str) -> np.ndarray:
        return self._data.site_xpos[self._model.site(name).id].copy()

    def _qpos(self, i: int) -> float:
        return float(self._data.qpos[i])

    def _near(self, target: np.ndarray, tol: float = 0.012) -> bool:
        return bool(np.linalg.norm(self._ee() - target) < tol)

    def _plan(self) -> list[tuple[Any, float, Any]]:
        handle0 = self._site_pos("microhandle_site")
        hinge = self._data.xanchor[self._model.joint("microwave").id].copy()
        kettle0 = self._site_pos("kettle_site")
        light0 = self._site_pos("light_site")
        slide0 = self._site_pos("slide_site")
        fwd = np.array([0.0, 1.0, 0.0])
        phases: list[tuple[Any, float, Any]] = []

        def waypoint(point, fingers, tol=0.015):
            point = np.asarray(point, np.float64)
            phases.append((lambda: point, fingers, lambda: self._near(point, tol)))

        def timed(point_fn, fingers, steps):
            phases.append((point_fn, fingers, lambda: self.timer >= steps))

        # microwave: grasp the vertical handle bar from the front, pull it round the hinge
        waypoint(handle0 - 0.12 * fwd, OPEN)
        waypoint(handle0 + 0.005 * fwd, OPEN, 0.01)
        timed(lambda: handle0 + 0.005 * fwd, CLOSE, 5)

        def door_target():
            angle = self._qpos(22) - 0.25
            return hinge + _rotz(angle - self._qpos(22)) @ (
                self._site_pos("microhandle_site") - hinge
            )

        phases.append((door_target, CLOSE, lambda: self._qpos(22) < -1.1))
        timed(lambda: self._site_pos("microhandle_site") - 0.0 * fwd, OPEN, 4)
        phases.append((lambda: self._site_pos("microhandle_site") - 0.12 * fwd + _v(0.1, 0, 0),
                       OPEN, lambda: self.timer >= 8))  # fmt: skip
        # kettle: push it from behind, 0.35 m forward onto the top-left burner
        body = kettle0 + _v(0, 0, -0.17)
        waypoint(body - 0.18 * fwd + _v(0, 0, 0.1), CLOSE, 0.03)
        waypoint(body - 0.14 * fwd, CLOSE, 0.02)
        waypoint(body + _v(0.04, 0.30, 0.0), CLOSE, 0.02)
        waypoint(body + _v(0.04, 0.05, 0.15), CLOSE, 0.03)
        # light switch: push its lever to the left
        waypoint(light0 + _v(0.06, -0.10, 0.0), CLOSE, 0.02)
        waypoint(light0 + _v(0.06, 0.0, 0.0), CLOSE, 0.015)
        waypoint(light0 + _v(-0.10, 0.0, 0.0), CLOSE, 0.02)
        waypoint(light0 + _v(-0.10, -0.12, 0.0), CLOSE, 0.03)
        # slide cabinet: push its door to the right
        waypoint(slide0 + _v(-0.08, -0.12, 0.0), CLOSE, 0.02)
        waypoint(slide0 + _v(-0.08, 0.0, 0.0), CLOSE, 0.015)
        waypoint(slide0 + _v(0.25, 0.0, 0.0), CLOSE, 0.02)
        return phases

    # ------------------------------------------------------------------ control
    def act(self, env: StageEnv, obs: dict[str, np.ndarray]) -> np.ndarray:
        import mujoco

        if self.phase < len(self._phases):
            target_fn, fingers, done = self._phases[self.phase]
            target = np.asarray(target_fn(), np.float64)
            self.timer += 1
            if done() or self.timer > self.max_phase_steps:
                self.phase += 1
                self.timer = 0
        else:
            target, fingers = self._ee(), CLOSE
        model, data = self._model, self._data
        jacp = np.zeros((3, model.nv))
        jacr = np.zeros((3, model.nv))
        mujoco.mj_jacSite(model, data, jacp, jacr, self._site)
        jac = np.vstack([jacp[:, :7], jacr[:, :7]])
        rot = data.site_xmat[self._site].reshape(3, 3)
        err = np.concatenate([target - self._ee(), 0.5 * axis_angle(self._rot @ rot.T)])
        err[:3] = np.clip(err[:3], -0.08, 0.08)
        dq = jac.T @ np.linalg.solve(jac @ jac.T + self.damping**2 * np.eye(6), err)
        action = np.zeros(9, np.float32)
        action[:7] = np.clip(self.gain * dq / (self._VEL * self._DT), -1.0, 1.0)
        action[7:] = fingers
        return action


# Not registered: this controller is unfinished (see the class docstring), and the demo
# tools would take a registered expert as ready to ship.
