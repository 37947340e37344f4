"""Kinematics of ManiSkill's Unitree G1 (upper body) for the scripted humanoid experts.

Robot geometry and control only, no task logic:

- the joint tables of the 25 controlled joints (torso, arms, fingers) and the closed-hand
  finger positions;
- :class:`G1Kinematics`: forward kinematics and damped least-squares inverse kinematics on
  SAPIEN's Pinocchio model of the robot, in the world frame, over :class:`IKTask` rows made
  by :func:`pos_task` (pull a point of a link to a world position) and :func:`axis_task`
  (turn a link axis to a world direction);
- :func:`joint_action`: joint targets to a normalised ``pd_joint_delta_pos`` action.

The ``pd_joint_delta_pos`` controller sets each control step's drive target to the *current*
joint position plus the (scaled) action, so it behaves like a velocity command: measured from
rest, one agent step (2 control steps) moves a free body joint by ~0.79 x 0.2 rad and a finger
joint by ~0.78 x 0.5 rad per unit action (:data:`BODY_RATE`, :data:`FINGER_RATE`).
:func:`joint_action` divides the wanted joint motion by these rates.

Example:
    >>> import numpy as np
    >>> target = np.zeros(N_JOINTS)
    >>> target[TORSO], target[RIGHT_ARM[3]] = 0.5 * BODY_RATE, 1.0  # the elbow: too far
    >>> joint_action(np.zeros(N_JOINTS), target)[[TORSO, RIGHT_ARM[3]]].tolist()
    [0.5, 1.0]
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "BODY_RATE",
    "FINGER_RATE",
    "LEFT_ARM",
    "LEFT_HAND_CLOSED",
    "N_BODY",
    "N_JOINTS",
    "RIGHT_ARM",
    "RIGHT_HAND_CLOSED",
    "TORSO",
    "G1Kinematics",
    "IKTask",
    "axis_task",
    "joint_action",
    "pos_task",
]

BODY_RATE = 0.158
"""Motion (rad) of a torso or arm joint in one agent step per unit action, from rest."""
FINGER_RATE = 0.39
"""Motion (rad) of a finger joint in one agent step per unit action, from rest."""
N_JOINTS = 25
"""Controlled joints: the body joints (torso, then the arms interleaved), then the fingers."""
N_BODY = 11
"""Body joints (torso and arms); joints ``N_BODY:`` are the 14 finger joints."""

TORSO = 0
"""The torso (waist yaw) joint."""
RIGHT_ARM = (2, 4, 6, 8, 10)
"""Right shoulder pitch, roll, yaw, elbow pitch, roll."""
LEFT_ARM = (1, 3, 5, 7, 9)
"""Left shoulder pitch, roll, yaw, elbow pitch, roll."""
RIGHT_HAND_CLOSED = {15: 1.0, 16: 1.0, 21: 1.0, 22: 1.0, 20: -0.6, 24: -1.0}
"""Right finger joint -> its closed position (the sign is the joint's closing direction)."""
LEFT_HAND_CLOSED = {12: -1.0, 13: -1.0, 18: -1.0, 19: -1.0, 17: 0.6, 23: 1.0}
"""Left finger joint -> its closed position (the mirror of :data:`RIGHT_HAND_CLOSED`)."""
_RIGHT_ROLL, _LEFT_ROLL = RIGHT_ARM[1], LEFT_ARM[1]  # the shoulder rolls


def joint_action(q: np.ndarray, target: np.ndarray, gain: float = 1.0) -> np.ndarray:
    """The normalised ``pd_joint_delta_pos`` action that moves the joints from ``q`` towards
    ``target`` in one agent step, clipped to [-1, 1]."""
    rate = np.full(N_JOINTS, FINGER_RATE)
    rate[:N_BODY] = BODY_RATE
    return np.clip(gain * (target - q) / rate, -1.0, 1.0).astype(np.float32)


@dataclass
class IKTask:
    """One row block of the IK: ``kind`` "pos" pulls a point of ``link`` (``offset`` in the
    link frame) to ``target`` (world); "axis" turns the link's local ``offset`` axis to the
    world direction ``target``."""

    kind: str
    link: str
    target: np.ndarray
    offset: np.ndarray
    weight: Any = 1.0
    """A scalar, or for "pos" one weight per world axis."""


def pos_task(link: str, target: Any, weight: Any = 1.0, offset: Any = (0, 0, 0)) -> IKTask:
    """Pull the point ``offset`` (link frame) of ``link`` to the world position ``target``."""
    return IKTask("pos", link, np.asarray(target, float), np.asarray(offset, float), weight)


def axis_task(link: str, local: Any, target: Any, weight: float = 0.3) -> IKTask:
    """Turn the axis ``local`` (link frame) of ``link`` to the world direction ``target``."""
    direction = np.asarray(target, float)
    return IKTask("axis", link, direction / np.linalg.norm(direction), np.asarray(local, float),
                  weight)  # fmt: skip


class G1Kinematics:
    """Forward kinematics, Jacobians and damped least-squares IK of the G1 (world frame).

    Built from a ManiSkill G1 env (``env.unwrapped.maniskill_env``); joint vectors are the
    robot's full ``qpos``. The shoulder-roll limits are narrowed so that the upper arms stay
    clear of the torso (:meth:`solve`'s ``inward_roll`` relaxes that).

    Example:
        >>> import gymnasium as gym, numpy as np, stagegym
        >>> env = gym.make("StageGym/HumanoidPlaceApple-v0", obs_mode="state", cameras=())
        >>> _ = env.reset(seed=0)
        >>> ms = env.unwrapped.maniskill_env
        >>> kin = G1Kinematics(ms)
        >>> q = ms.agent.robot.get_qpos()[0].numpy().astype(float)
        >>> tcp, _ = kin.frame(q, "right_tcp_link")
        >>> bool(np.allclose(tcp, ms.agent.right_tcp.pose.p[0].numpy(), atol=1e-4))
        True
        >>> goal = tcp + [0.05, 0.0, 0.05]
        >>> reach = [pos_task("right_tcp_link", goal)]
        >>> q_goal = kin.solve(q, reach, (TORSO, *RIGHT_ARM), iters=100)
        >>> bool(np.linalg.norm(kin.frame(q_goal, "right_tcp_link")[0] - goal) < 1e-3)
        True
        >>> env.close()
    """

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
        # not filtered): keep them rolled outwards
        self.upper[_RIGHT_ROLL] = min(self.upper[_RIGHT_ROLL], -0.05)
        self.lower[_LEFT_ROLL] = max(self.lower[_LEFT_ROLL], 0.05)

    def frame(self, q: np.ndarray, link: str) -> tuple[np.ndarray, np.ndarray]:
        """World position and rotation matrix of ``link`` at joint positions ``q``."""
        self.model.compute_forward_kinematics(q)
        pose = self.model.get_link_pose(self.links[link]).to_transformation_matrix()
        return self.base_p + self.base_r @ pose[:3, 3], self.base_r @ pose[:3, :3]

    def solve(
        self,
        q: np.ndarray,
        tasks: list[IKTask],
        joints: tuple[int, ...],
        *,
        iters: int = 12,
        damping: float = 0.05,
        max_step: float = 0.3,
        posture: np.ndarray | None = None,
        posture_weight: float = 0.02,
        inward_roll: float = 0.0,
    ) -> np.ndarray:
        """Joint positions near ``q`` (only ``joints`` move) that best meet ``tasks``;
        ``posture``: joint positions the solution is weakly pulled towards (keeps the
        redundant arm away from odd elbow-up solutions at the joint limits); ``inward_roll``
        (rad) lets the shoulders roll that far past the torso-collision guard (when a held
        object keeps the hands out)."""
        q = np.asarray(q, float).copy()
        cols = list(joints)
        lower, upper = self.lower.copy(), self.upper.copy()
        upper[_RIGHT_ROLL] += inward_roll
        lower[_LEFT_ROLL] -= inward_roll
        for _ in range(iters):
            rows, errs = [], []
            if posture is not None:  # the torso is free: it is what centres the hands
                arm = [c for c in cols if c != TORSO]
                pull = np.zeros((len(arm), len(cols)))
                pull[np.arange(len(arm)), [cols.index(c) for c in arm]] = posture_weight
                rows.append(pull)
                errs.append(posture_weight * (posture[arm] - q[arm]))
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
                    weight = np.broadcast_to(task.weight, (3,))[:, None]
                    rows.append(weight * jp)
                    errs.append(weight[:, 0] * (task.target - point))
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
            q[cols] = np.clip(q[cols] + dq, lower[cols], upper[cols])
            if np.abs(err).max() < 1e-3:
                break
        return q


def _skew(v: np.ndarray) -> np.ndarray:
    """The cross-product matrix of ``v``: ``_skew(v) @ w == np.cross(v, w)``."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
