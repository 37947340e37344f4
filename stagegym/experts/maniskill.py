"""Experts for the ManiSkill3 Panda tasks, acting in ``pd_ee_delta_pose``.

- :class:`MotionPlannerExpert` (PickPlace, StackCube, LiftPegUpright, PegInsertion) runs
  ManiSkill's shipped motion-planning solution
  (``mani_skill.examples.motionplanning.panda.solutions``) on a headless twin of the task in
  ``pd_joint_pos`` (reset to the same seed and then to the task's exact simulator state),
  records the end-effector pose and gripper command of every control step, and tracks that
  trajectory closed-loop in our env: each agent step aims at the pose the plan reaches one
  agent step later, from the *measured* end-effector pose, and waits for the arm when it lags.
  PegInsertion replaces the plan's open-loop insertion by a closed-loop one (align the peg
  measured in the hand with the hole axis, then push along it); the plan only grasps.
- :class:`PokeCubeExpert`: our own scripted expert from privileged state (ManiSkill ships no
  solution): grasp the peg's tail, lift it a little, line its head up behind the cube and
  push the cube along the peg axis onto the goal.
- The two Unitree G1 humanoid tasks: scripted experts in :mod:`stagegym.experts.humanoid`
  (joint-delta control through an IK of the robot), registered on import of this module.

The success rates over 50 seeded episodes are printed by ``benchmarks/bench_maniskill.py
--experts``.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from stagegym.core import StageEnv
from stagegym.experts import register_expert

__all__ = ["MotionPlannerExpert", "PokeCubeExpert", "ee_delta_action"]

_POS_SCALE = 0.1  # pd_ee_delta_pose: a normalised action of 1 moves 0.1 m per control step
_ROT_SCALE = 0.1  # ... and rotates 0.1 rad per control step


def _pose_np(pose: Any) -> tuple[np.ndarray, np.ndarray]:
    raw = pose.raw_pose.detach().cpu().numpy().reshape(-1)
    return raw[:3].astype(np.float64), raw[3:7].astype(np.float64)


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def _quat_conj(q: np.ndarray) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]])


def _quat_to_xyz_euler(q: np.ndarray) -> np.ndarray:
    # intrinsic XYZ (the convention of ManiSkill's euler_angles_to_matrix(..., "XYZ"))
    w, x, y, z = q / np.linalg.norm(q)
    r = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    beta = np.arcsin(np.clip(r[0, 2], -1.0, 1.0))
    alpha = np.arctan2(-r[1, 2], r[2, 2])
    gamma = np.arctan2(-r[0, 1], r[0, 0])
    return np.array([alpha, beta, gamma])


def _rotation_error(q_target: np.ndarray, q_current: np.ndarray) -> np.ndarray:
    """Rotation taking ``q_current`` to ``q_target`` in the fixed frame, as XYZ euler angles."""
    delta = _quat_mul(q_target, _quat_conj(q_current))
    if delta[0] < 0:  # the short way round
        delta = -delta
    return _quat_to_xyz_euler(delta)


def ee_delta_action(
    env: StageEnv,
    target_p: np.ndarray,
    target_q: np.ndarray,
    gripper: float,
    gain: float = 1.0,
) -> np.ndarray:
    """The ``pd_ee_delta_pose`` action that moves the tcp towards a pose (robot base frame)
    within one agent step (``action_repeat`` control steps), clipped to [-1, 1]."""
    ms = env.unwrapped.maniskill_env
    cur_p, cur_q = _pose_np(ms.agent.robot.pose.inv() * ms.agent.tcp.pose)
    steps = env.unwrapped.action_repeat
    dp = gain * (target_p - cur_p) / (steps * _POS_SCALE)
    # measured: a positive rotation action turns the tcp the other way round than the XYZ
    # euler delta of ManiSkill's docs suggests, so the error is taken current -> target inverted
    dr = gain * _rotation_error(cur_q, target_q) / (steps * _ROT_SCALE)
    action = np.concatenate([np.clip(dp, -1, 1), dr, [gripper]]).astype(np.float32)
    norm = np.linalg.norm(action[3:6])
    if norm > 1:
        action[3:6] /= norm
    return action


def _base_frame(ms: Any, pose: Any) -> tuple[np.ndarray, np.ndarray]:
    return _pose_np(ms.agent.robot.pose.inv() * pose)


class _PlanRecorder(gym.Wrapper):
    """Resets the planning twin to the task's exact state and records every control step."""

    def __init__(self, env: gym.Env, state: Any) -> None:
        super().__init__(env)
        self._state = state
        self.poses: list[tuple[np.ndarray, np.ndarray]] = []
        self.grippers: list[float] = []

    def reset(self, **kwargs: Any) -> Any:
        obs, info = self.env.reset(**kwargs)
        self.env.unwrapped.set_state(self._state)
        return obs, info

    def step(self, action: Any) -> Any:
        out = self.env.step(action)
        ms = self.env.unwrapped
        self.poses.append(_base_frame(ms, ms.agent.tcp.pose))
        self.grippers.append(float(np.asarray(action).reshape(-1)[-1]))
        return out


class MotionPlannerExpert:
    """ManiSkill's motion-planning solution, converted to closed-loop ``pd_ee_delta_pose``.

    ``solution`` names a ``solve`` function in
    ``mani_skill.examples.motionplanning.panda.solutions``. ``insert`` switches to the
    closed-loop peg insertion once the plan has grasped the peg (PegInsertion). ``speedup``:
    plan control steps advanced per control step while the arm keeps up (ee-delta control is
    not bound by the planner's joint velocity limits; LiftPegUpright's plan alone takes 210
    control steps, more than the 100 x 2 of an episode).
    """

    name = "maniskill-motionplanner"
    env_kwargs: ClassVar[dict[str, Any]] = {"obs_mode": "state", "cameras": ()}

    #: the plan waits for the arm while it is further than this from the current waypoint
    pos_tolerance = 0.01
    rot_tolerance = 0.1
    #: agent steps to hold still when the plan opens or closes the gripper
    gripper_dwell = 3

    def __init__(self, solution: str, *, insert: bool = False, speedup: int = 1) -> None:
        self.solution = solution
        self.insert = insert
        self.speedup = speedup
        self._twin: Any = None
        self._twin_task: str | None = None
        self.plan_ok = False

    def _solve(self) -> Callable[..., Any]:
        module = importlib.import_module("mani_skill.examples.motionplanning.panda.solutions")
        return getattr(module, self.solution)

    def _planning_twin(self, env: StageEnv) -> Any:
        if self._twin is None or self._twin_task != env.task.id:
            from mani_skill.utils.registration import REGISTERED_ENVS

            ms = env.maniskill_env
            self._twin = REGISTERED_ENVS[env.task.backend_id].cls(
                obs_mode="none",
                reward_mode="none",
                control_mode="pd_joint_pos",
                render_backend="none",
                robot_uids=ms.robot_uids,
            )
            self._twin_task = env.task.id
        return self._twin

    def reset(self, env: StageEnv) -> None:
        env = env.unwrapped
        ms = env.maniskill_env
        recorder = _PlanRecorder(self._planning_twin(env), ms.get_state())
        result = self._solve()(recorder, seed=env.episode_seed, debug=False, vis=False)
        self.plan_ok = not (isinstance(result, int) and result == -1)
        self._poses = recorder.poses or [_base_frame(ms, ms.agent.tcp.pose)]
        self._grippers = recorder.grippers or [1.0]
        self._i = 0
        self._dwell = 0
        self._inserting = False
        self._insert_depth = 0.0
        self._integral = np.zeros(3)

    def act(self, env: StageEnv, obs: dict[str, np.ndarray]) -> np.ndarray:
        env = env.unwrapped
        ms = env.maniskill_env
        if self.insert and (self._inserting or self._grasp_done(ms)):
            return self._insert_action(env)
        if self._dwell > 0:  # let the fingers finish closing/opening before moving on
            self._dwell -= 1
        else:
            cur_p, cur_q = _base_frame(ms, ms.agent.tcp.pose)
            p, q = self._poses[self._i]
            angle = np.linalg.norm(_rotation_error(q, cur_q))
            if np.linalg.norm(p - cur_p) < self.pos_tolerance and angle < self.rot_tolerance:
                nxt = min(self._i + env.action_repeat * self.speedup, len(self._poses) - 1)
                change = next(
                    (j for j in range(self._i + 1, nxt + 1)
                     if self._grippers[j] != self._grippers[self._i]),
                    None,
                )  # fmt: skip
                if change is not None:
                    nxt, self._dwell = change, self.gripper_dwell
                self._i = nxt
        p, q = self._poses[self._i]
        return ee_delta_action(env, p, q, self._grippers[self._i], gain=1.5)

    # -------------------------------------------------------------- closed-loop insertion
    def _grasp_done(self, ms: Any) -> bool:
        # the plan has closed the gripper and the peg is held: start inserting
        closed = self._i > 0 and self._grippers[self._i] < 0
        return closed and bool(ms.agent.is_grasping(ms.peg, max_angle=20)[0])

    def _insert_action(self, env: StageEnv) -> np.ndarray:
        import sapien

        ms = env.maniskill_env
        self._inserting = True
        half_length = float(ms.peg_half_sizes[0, 0])
        goal = ms.goal_pose.sp  # the peg pose that puts its head in the hole
        peg = ms.peg.pose.sp
        tcp = ms.agent.tcp.pose.sp
        peg_in_goal = goal.inv() * peg
        yz_error = np.linalg.norm(peg_in_goal.p[1:])
        head_in_goal = goal.inv() * ms.peg_head_pose.sp
        tilt = np.linalg.norm(_rotation_error(np.array([1.0, 0, 0, 0]), peg_in_goal.q))
        aligned = yz_error < 0.004 and np.linalg.norm(head_in_goal.p[1:]) < 0.004 and tilt < 0.05
        standoff = half_length + 0.05
        if aligned:
            # advance along the hole axis in small steps once lined up
            # ... and stop with the head 5 mm past the hole centre (success needs x >= -0.015)
            self._insert_depth = min(self._insert_depth + 0.01, standoff + 0.005)
        depth = standoff - self._insert_depth
        desired_peg = goal * sapien.Pose([-depth, 0, 0])
        desired_tcp = desired_peg * (peg.inv() * tcp)
        base_inv = ms.agent.robot.pose.sp.inv()
        target = base_inv * desired_tcp
        # integral term: the arm sags a few mm under the held peg, more than the 3 mm clearance
        cur_p, _ = _base_frame(ms, ms.agent.tcp.pose)
        self._integral = np.clip(self._integral + 0.5 * (target.p - cur_p), -0.02, 0.02)
        goal_p = np.asarray(target.p) + self._integral
        return ee_delta_action(env, goal_p, np.asarray(target.q), -1.0, gain=2.0)


class PokeCubeExpert:
    """Scripted PokeCube expert from privileged state (peg and cube poses)."""

    name = "stagegym-scripted"
    env_kwargs: ClassVar[dict[str, Any]] = {"obs_mode": "state", "cameras": ()}

    #: grasp this far behind the peg centre (m), leaving the head free
    grasp_offset = 0.06

    def reset(self, env: StageEnv) -> None:
        self._phase = "reach"
        self._t = 0

    def act(self, env: StageEnv, obs: dict[str, np.ndarray]) -> np.ndarray:
        import sapien

        env = env.unwrapped
        ms = env.maniskill_env
        base_inv = ms.agent.robot.pose.sp.inv()
        peg = ms.peg.pose.sp
        tcp = ms.agent.tcp.pose.sp
        cube_p = ms.cube.pose.sp.p
        goal_p = ms.goal_region.pose.sp.p
        # gripper pointing down, fingers closing across the peg (the peg's y axis)
        peg_x = peg.to_transformation_matrix()[:3, 0]
        closing = np.cross([0.0, 0.0, 1.0], peg_x)
        closing /= np.linalg.norm(closing)
        if closing @ tcp.to_transformation_matrix()[:3, 1] < 0:  # the nearer of the two yaws
            closing = -closing
        grasp = ms.agent.build_grasp_pose(
            np.array([0.0, 0.0, -1.0]), closing, peg.p - self.grasp_offset * peg_x
        )
        self._t += 1

        def go(pose: Any, grip: float, gain: float = 1.5) -> np.ndarray:
            target = base_inv * pose
            return ee_delta_action(env, np.asarray(target.p), np.asarray(target.q), grip, gain)

        def near(pose: Any, tol: float = 0.008, rot_tol: float = 0.05) -> bool:
            angle = np.linalg.norm(_rotation_error(np.asarray(pose.q), np.asarray(tcp.q)))
            return float(np.linalg.norm(tcp.p - pose.p)) < tol and angle < rot_tol

        if self._phase == "reach":
            above = sapien.Pose([0, 0, 0.08]) * grasp
            if near(above, 0.015):
                self._phase = "descend"
            return go(above, 1.0)
        if self._phase == "descend":
            if near(grasp, 0.006):
                self._phase, self._t = "close", 0
            return go(grasp, 1.0)
        if self._phase == "close":
            if self._t >= 4:
                self._phase = "align"
            return go(grasp, -1.0)
        # the peg is held: steer its head, measured, through the tcp
        head = np.asarray(ms.peg_head_pose.sp.p)
        push_dir = goal_p[:2] - cube_p[:2]
        push_dir = push_dir / max(np.linalg.norm(push_dir), 1e-6)
        contact = cube_p[:2] - push_dir * (0.02 + 0.015)
        if self._phase == "align":
            want = np.array([*contact, 0.035])
            if np.linalg.norm(head[:2] - want[:2]) < 0.006:
                self._phase = "push"
        else:  # push: drive the head until the cube centre sits on the goal
            remaining = goal_p[:2] - cube_p[:2]
            if np.linalg.norm(remaining) < 0.01:
                self._phase = "hold"
            step = 0.0 if self._phase == "hold" else min(0.015, float(np.linalg.norm(remaining)))
            want = np.array([*(head[:2] + push_dir * step), 0.035])
            if self._phase == "hold":
                want = head.copy()
        target_tcp = sapien.Pose(np.asarray(tcp.p) + (want - head), grasp.q)
        return go(target_tcp, -1.0, gain=1.0)


register_expert("StageGym/PickPlace-v0", lambda: MotionPlannerExpert("solvePickCube"))
register_expert("StageGym/StackCube-v0", lambda: MotionPlannerExpert("solveStackCube"))
register_expert(
    "StageGym/LiftPegUpright-v0", lambda: MotionPlannerExpert("solveLiftPegUpright", speedup=2)
)
register_expert(
    "StageGym/PegInsertion-v0", lambda: MotionPlannerExpert("solvePegInsertionSide", insert=True)
)
register_expert("StageGym/PokeCube-v0", PokeCubeExpert)

# the G1 experts register themselves (same backend, so get_expert imports only this module)
import stagegym.experts.humanoid  # noqa: E402, F401
