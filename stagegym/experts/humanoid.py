"""Scripted experts for the two Unitree G1 humanoid tasks, from privileged state.

ManiSkill ships no solution for its G1 tasks; these are ours. Both are phase machines over
hand targets computed from the object poses (read from the simulator, never from images):

- every agent step, the target of the moving hand(s) advances at most a few centimetres
  from the *measured* hand position towards the phase's goal, a damped least-squares
  inverse kinematics on SAPIEN's Pinocchio model of the robot turns the target (tcp position
  plus the direction of one or two palm axes) into joint targets, and
- :func:`joint_action` turns joint targets into the ``pd_joint_delta_pos`` action.

The controller sets each control step's drive target to the *current* joint position plus
the (scaled) action, so it behaves like a velocity command: measured from rest, one agent
step (2 control steps) moves a free body joint by ~0.79 x 0.2 rad and a finger joint by
~0.78 x 0.5 rad per unit action. :func:`joint_action` divides the wanted joint motion by
these rates.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from stagegym.core import StageEnv
from stagegym.experts import register_expert

__all__ = [
    "G1Kinematics",
    "HumanoidPlaceAppleExpert",
    "HumanoidTransportBoxExpert",
    "joint_action",
]

#: joint motion (rad) in one agent step per unit action, measured from rest (see module doc)
BODY_RATE = 0.158
FINGER_RATE = 0.39
#: the 25 controlled joints: torso, arms (11 "body" joints), then the 14 finger joints
N_BODY, N_JOINTS = 11, 25

TORSO = 0
RIGHT_ARM = (2, 4, 6, 8, 10)  # shoulder pitch, roll, yaw, elbow pitch, roll
LEFT_ARM = (1, 3, 5, 7, 9)
# finger joint -> closed position (sign: the closing direction of each joint)
RIGHT_HAND_CLOSED = {15: 1.0, 16: 1.0, 21: 1.0, 22: 1.0, 20: -0.6, 24: -1.0}
LEFT_HAND_CLOSED = {12: -1.0, 13: -1.0, 18: -1.0, 19: -1.0, 17: 0.6, 23: 1.0}


def joint_action(q: np.ndarray, target: np.ndarray, gain: float = 1.0) -> np.ndarray:
    """The normalised ``pd_joint_delta_pos`` action that moves the joints from ``q`` towards
    ``target`` in one agent step, clipped to [-1, 1]."""
    rate = np.full(N_JOINTS, FINGER_RATE)
    rate[:N_BODY] = BODY_RATE
    return np.clip(gain * (target - q) / rate, -1.0, 1.0).astype(np.float32)


@dataclass
class Task:
    """One row block of the IK: ``kind`` "pos" pulls a point of ``link`` (``offset`` in the
    link frame) to ``target`` (world); "axis" turns the link's local ``offset`` axis to the
    world direction ``target``."""

    kind: str
    link: str
    target: np.ndarray
    offset: np.ndarray
    weight: float = 1.0


def pos_task(link: str, target: Any, weight: float = 1.0, offset: Any = (0, 0, 0)) -> Task:
    return Task("pos", link, np.asarray(target, float), np.asarray(offset, float), weight)


def axis_task(link: str, local: Any, target: Any, weight: float = 0.3) -> Task:
    direction = np.asarray(target, float)
    return Task("axis", link, direction / np.linalg.norm(direction), np.asarray(local, float),
                weight)  # fmt: skip


class G1Kinematics:
    """Forward kinematics, Jacobians and damped least-squares IK of the G1 (world frame)."""

    def __init__(self, ms: Any) -> None:
        robot = ms.agent.robot
        self.model = robot.create_pinocchio_model()
        self.links = {link.name: i for i, link in enumerate(robot.links)}
        base = robot.pose.sp
        self.base_p = np.asarray(base.p, float)
        self.base_r = base.to_transformation_matrix()[:3, :3]
        limits = robot.get_qlimits()[0].cpu().numpy().astype(float)
        self.lower, self.upper = limits[:, 0], limits[:, 1]
        # the upper arms hit the torso when the shoulders roll inwards (their collision is
        # not filtered, measured: 13 N s of impulse at roll 0.1): keep them rolled outwards
        self.upper[4] = min(self.upper[4], -0.05)
        self.lower[3] = max(self.lower[3], 0.05)

    def frame(self, q: np.ndarray, link: str) -> tuple[np.ndarray, np.ndarray]:
        """World position and rotation matrix of ``link`` at joint positions ``q``."""
        self.model.compute_forward_kinematics(q)
        pose = self.model.get_link_pose(self.links[link]).to_transformation_matrix()
        return self.base_p + self.base_r @ pose[:3, 3], self.base_r @ pose[:3, :3]

    def solve(
        self,
        q: np.ndarray,
        tasks: list[Task],
        joints: tuple[int, ...],
        *,
        iters: int = 12,
        damping: float = 0.05,
        max_step: float = 0.3,
    ) -> np.ndarray:
        """Joint positions near ``q`` (only ``joints`` move) that best meet ``tasks``."""
        q = np.asarray(q, float).copy()
        cols = list(joints)
        for _ in range(iters):
            rows, errs = [], []
            for task in tasks:
                p, rot = self.frame(q, task.link)
                jac = self.model.compute_single_link_local_jacobian(q, self.links[task.link])
                # body-frame Jacobian -> world-aligned linear / angular parts at the link origin
                jv = self.base_r @ rot @ jac[:3, cols]
                jw = self.base_r @ rot @ jac[3:, cols]
                if task.kind == "pos":
                    arm = rot @ task.offset
                    point = p + arm
                    jp = jv - _skew(arm) @ jw
                    rows.append(task.weight * jp)
                    errs.append(task.weight * (task.target - point))
                else:
                    axis = rot @ task.offset
                    rows.append(task.weight * (-_skew(axis) @ jw))
                    errs.append(task.weight * (task.target - axis))
            jac_all = np.concatenate(rows)
            err = np.concatenate(errs)
            lhs = jac_all @ jac_all.T + damping**2 * np.eye(len(err))
            dq = jac_all.T @ np.linalg.solve(lhs, err)
            norm = np.abs(dq).max()
            if norm > max_step:
                dq *= max_step / norm
            q[cols] = np.clip(q[cols] + dq, self.lower[cols], self.upper[cols])
            if np.abs(err).max() < 1e-3:
                break
        return q


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _p(pose: Any) -> np.ndarray:
    return pose.p[0].detach().cpu().numpy().astype(float)


def _step_towards(current: np.ndarray, goal: np.ndarray, max_step: float) -> np.ndarray:
    delta = goal - current
    dist = float(np.linalg.norm(delta))
    return goal if dist <= max_step else current + delta * (max_step / dist)


class _G1Expert:
    env_kwargs: ClassVar[dict[str, Any]] = {"obs_mode": "state", "cameras": ()}
    name = "stagegym-scripted"

    def _setup(self, env: StageEnv) -> Any:
        ms = env.unwrapped.maniskill_env
        if getattr(self, "_kin_env", None) is not ms:
            self.kin = G1Kinematics(ms)
            self._kin_env = ms
        return ms

    @staticmethod
    def _qpos(ms: Any) -> np.ndarray:
        return ms.agent.robot.get_qpos()[0].cpu().numpy().astype(float)


class HumanoidPlaceAppleExpert(_G1Expert):
    """PlaceApple: grasp with the right hand, carry over the bowl, drop, lift the hand.

    At reset a position-only IK from the standing pose to the grasp point (the apple centre,
    raised a little so the lower finger clears the counter) fixes the hand orientation: its
    palm normal ``n`` (palm +y) and finger direction (palm +x). Phases: ``reach`` the tcp to
    7 cm behind the grasp point along ``-n`` (and 3 cm higher), holding that orientation;
    ``approach`` along ``n`` until the apple sits at the tcp, between palm, thumb and the
    two fingers; ``close`` the right fingers and thumb; ``lift`` 10 cm; ``carry`` the
    (measured) apple to above the bowl; ``release`` (open the hand); ``retract`` the hand
    straight up, above bowl + 0.125 m (ManiSkill's success test).
    """

    grasp_raise = 0.012  # grasp point above the apple centre (m)
    standoff = 0.07  # pre-grasp distance along -n (m)
    carry_height = 0.10  # lift and carry the apple this much above the table (m)
    speed = 0.04  # max target advance per agent step (m)

    def reset(self, env: StageEnv) -> None:
        ms = self._setup(env)
        q = self._qpos(ms)
        self.rest = q.copy()
        grasp = _p(ms.apple.pose) + np.array([0.0, 0.0, self.grasp_raise])
        q_grasp = self.kin.solve(q, [pos_task("right_tcp_link", grasp)], (TORSO, *RIGHT_ARM),
                                 iters=200)  # fmt: skip
        _, rot = self.kin.frame(q_grasp, "right_palm_link")
        self.normal, self.fingers_dir = rot[:, 1].copy(), rot[:, 0].copy()
        self.phase = "reach"
        self.t = 0
        self.hold = np.zeros(3)
        self.last_tcp = np.zeros(3)

    def _arm_target(self, ms: Any, q: np.ndarray, goal: np.ndarray, oriented: bool) -> np.ndarray:
        tcp = _p(ms.agent.right_tcp.pose)
        target = _step_towards(tcp, goal, self.speed)
        tasks = [pos_task("right_tcp_link", target)]
        if oriented:
            tasks += [
                axis_task("right_palm_link", (0, 1, 0), self.normal, 0.3),
                axis_task("right_palm_link", (1, 0, 0), self.fingers_dir, 0.3),
            ]
        return self.kin.solve(q, tasks, (TORSO, *RIGHT_ARM))

    def act(self, env: StageEnv, obs: dict[str, np.ndarray]) -> np.ndarray:
        ms = self._setup(env)
        q = self._qpos(ms)
        apple, bowl = _p(ms.apple.pose), _p(ms.bowl.pose)
        tcp = _p(ms.agent.right_tcp.pose)
        self.t += 1
        closed = self.rest.copy()
        for j, v in RIGHT_HAND_CLOSED.items():
            closed[j] = v
        hand = self.rest
        grasp = apple + np.array([0.0, 0.0, self.grasp_raise])
        oriented = self.phase in ("reach", "approach", "close")
        if self.phase == "reach":
            goal = grasp - self.standoff * self.normal + np.array([0.0, 0.0, 0.03])
            if np.linalg.norm(goal - tcp) < 0.015:
                self.phase = "approach"
        if self.phase == "approach":
            goal = grasp
            # the fingers may brush the apple before the tcp is exactly there: close anyway
            dist = np.linalg.norm(goal - tcp)
            stalled = np.linalg.norm(tcp - self.last_tcp) < 0.002
            if dist < 0.008 or (stalled and dist < 0.02):
                self.phase, self.t, self.hold = "close", 0, tcp
        if self.phase == "close":
            goal, hand = self.hold, closed
            if self.t >= 4:
                self.phase = "lift"
                self.hold = tcp + np.array([0.0, 0.0, self.carry_height])
        if self.phase == "lift":
            goal, hand = self.hold, closed
            if tcp[2] > self.hold[2] - 0.02:
                self.phase = "carry"
        if self.phase == "carry":
            hand = closed
            want = bowl + np.array([0.0, 0.0, self.carry_height])
            goal = tcp + (want - apple)
            if np.linalg.norm((want - apple)[:2]) < 0.01:
                self.phase, self.t, self.hold = "release", 0, tcp
        if self.phase == "release":
            goal = self.hold
            if self.t >= 3:
                self.phase = "retract"
        if self.phase == "retract":
            goal = np.array([tcp[0], tcp[1], bowl[2] + 0.2])
        self.last_tcp = tcp
        q_target = self._arm_target(ms, q, goal, oriented)
        for j in (*LEFT_ARM, *range(N_BODY, N_JOINTS)):
            q_target[j] = hand[j]
        return joint_action(q, q_target)


class HumanoidTransportBoxExpert(_G1Expert):
    """TransportBox: placeholder (filled in below)."""

    def reset(self, env: StageEnv) -> None:
        self._setup(env)

    def act(self, env: StageEnv, obs: dict[str, np.ndarray]) -> np.ndarray:
        return np.zeros(N_JOINTS, np.float32)


register_expert("StageGym/HumanoidPlaceApple-v0", HumanoidPlaceAppleExpert)
register_expert("StageGym/HumanoidTransportBox-v0", HumanoidTransportBoxExpert)
