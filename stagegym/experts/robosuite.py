"""Scripted experts for the robosuite tasks, from privileged simulator state.

robosuite ships no scripted experts; these are ours. Each is a small phase machine over
end-effector waypoints computed from object poses read from the simulator (never from the
images), turned into ``OSC_POSE`` delta actions by :func:`osc_action`: the position error
scaled to the controller's 0.05 m per unit action, and an orientation hold (gripper pointing
down, its reset yaw) as an axis-angle error over 0.5 rad per unit.

- Lift: above the cube, down, close, lift 0.15 m, hold.
- Stack: grasp cube A as in Lift, carry it 0.1 m above cube B, lower it onto B, open, retreat
  upwards (success needs A released on B).
- PickPlaceCan: grasp the can, lift it clear of the bin walls, carry it over its target
  quarter of the other bin, lower, open, retreat (success needs the gripper away from it).
- Door: turn the gripper to point at the door with its fingers vertical (the hand is too
  wide to fit beside the door otherwise), grasp the handle bar from the front, turn it down
  along its arc until the latch is out of the frame (1.3 rad, measured), then pull gently
  along the door's arc about the hinge.

Measured success (50 seeded episodes each): see ``benchmarks/bench_experts_mujoco.py``.

Example:
    >>> from stagegym.experts import get_expert
    >>> get_expert("StageGym/RobosuiteLift-v0").name
    'robosuite-scripted'
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from stagegym.core import StageEnv
from stagegym.experts import register_expert
from stagegym.experts._geometry import axis_angle

__all__ = [
    "DoorExpert",
    "LiftExpert",
    "PickPlaceCanExpert",
    "RobosuiteExpert",
    "StackExpert",
    "osc_action",
]

_POS_SCALE = 0.05  # metres per unit action (robosuite's Panda OSC_POSE output_max)
_ROT_SCALE = 0.5  # radians per unit action
OPEN, CLOSE = -1.0, 1.0


def osc_action(
    eef_pos: np.ndarray,
    eef_rot: np.ndarray,
    target_pos: np.ndarray,
    target_rot: np.ndarray,
    grip: float,
    *,
    base_rot: np.ndarray | None = None,
    gain: float = 1.0,
) -> np.ndarray:
    """An ``OSC_POSE`` delta action moving the end effector towards a target pose.

    Positions and rotation matrices are in the world frame; ``base_rot`` (the robot base's
    orientation; the controller's input frame) maps them into the controller's frame.

    Example:
        >>> a = osc_action(np.zeros(3), np.eye(3), np.array([0.01, 0, 1.0]), np.eye(3), 1.0)
        >>> [round(float(x), 2) for x in a]
        [0.2, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    """
    base_rot = np.eye(3) if base_rot is None else base_rot
    delta = base_rot.T @ (np.asarray(target_pos) - eef_pos)
    rot_err = base_rot.T @ axis_angle(target_rot @ eef_rot.T)
    action = np.concatenate([gain * delta / _POS_SCALE, rot_err / _ROT_SCALE, [grip]])
    return np.clip(action, -1.0, 1.0).astype(np.float32)


class RobosuiteExpert:
    """Shared machinery: read poses from the simulator, step through phases.

    Subclasses implement :meth:`plan`, returning ``(target_pos, grip)`` for the current
    phase and advancing ``self.phase`` when a phase is done.
    """

    name = "robosuite-scripted"
    env_kwargs: ClassVar[dict[str, Any]] = {}

    def reset(self, env: StageEnv) -> None:
        rs = env.sim_env  # type: ignore[attr-defined]
        self._rs = rs
        self._sim = rs.sim
        robot = rs.robots[0]
        self._eef_site = robot.eef_site_id["right"]
        self._base = self._sim.model.body_name2id(robot.robot_model.root_body)
        self.phase = 0
        self.timer = 0
        # hold the reset orientation (pointing down) throughout
        self._target_rot = self._eef_rot().copy()
        self.setup()

    def setup(self) -> None:
        """Per-episode initialisation after :meth:`reset` (object ids, start poses)."""

    #: position gain: > 1 saturates the 5 cm per step command earlier, which shortens the
    #: slow final approach of the compliant OSC (it covers ~1.3 cm per step at best)
    gain: ClassVar[float] = 2.0
    #: x-y error (m) over an object at which the descent to grasp it starts
    align_tol: ClassVar[float] = 0.012

    def act(self, env: StageEnv, obs: dict[str, np.ndarray]) -> np.ndarray:
        target, grip = self.plan()
        self.timer += 1
        return osc_action(
            self.eef_pos(),
            self._eef_rot(),
            target,
            self._target_rot,
            grip,
            base_rot=self._sim.data.body_xmat[self._base].reshape(3, 3),
            gain=self.gain,
        )

    def plan(self) -> tuple[np.ndarray, float]:
        raise NotImplementedError

    # ----------------------------------------------------------------- helpers
    def eef_pos(self) -> np.ndarray:
        return np.array(self._sim.data.site_xpos[self._eef_site])

    def _eef_rot(self) -> np.ndarray:
        return np.array(self._sim.data.site_xmat[self._eef_site]).reshape(3, 3)

    def body_pos(self, body_id: int) -> np.ndarray:
        return np.array(self._sim.data.body_xpos[body_id])

    def near(self, target: np.ndarray, tol: float = 0.01) -> bool:
        return bool(np.linalg.norm(self.eef_pos() - target) < tol)

    def next_phase(self) -> None:
        self.phase += 1
        self.timer = 0

    def pick(self, obj: np.ndarray, *, lift_to: float, grasp_dz: float = 0.0):
        """Phases 0-3 of a top-down grasp; returns (target, grip) or None once lifted."""
        above = obj + np.array([0.0, 0.0, 0.06])
        grasp = obj + np.array([0.0, 0.0, grasp_dz])
        if self.phase == 0:  # over the object, open
            if np.linalg.norm((self.eef_pos() - above)[:2]) < self.align_tol:
                self.next_phase()
            return above, OPEN
        if self.phase == 1:  # straight down
            if abs(self.eef_pos()[2] - grasp[2]) < 0.01 or self.timer > 15:
                self.next_phase()
            return grasp, OPEN
        if self.phase == 2:  # close in place
            if self.timer >= 5:
                self.next_phase()
            return grasp, CLOSE
        if self.phase == 3:  # lift
            up = np.array([*self.eef_pos()[:2], lift_to])
            if self.eef_pos()[2] > lift_to - 0.03:
                self.next_phase()
            return up, CLOSE
        return None


class LiftExpert(RobosuiteExpert):
    """Grasp the cube from above and lift it 0.15 m."""

    def setup(self) -> None:
        self._cube = self._rs.cube_body_id
        self._lift_to = self._rs.table_offset[2] + 0.15

    def plan(self) -> tuple[np.ndarray, float]:
        step = self.pick(self.body_pos(self._cube), lift_to=self._lift_to)
        if step is not None:
            return step
        return np.array([*self.eef_pos()[:2], self._lift_to]), CLOSE


class StackExpert(RobosuiteExpert):
    """Grasp cube A, carry it above cube B, lower it onto B, let go, retreat."""

    def setup(self) -> None:
        rs = self._rs
        self._a, self._b = rs.cubeA_body_id, rs.cubeB_body_id
        self._carry_z = rs.table_offset[2] + 0.15
        # centre of A when resting on B, with the grip point at A's centre
        self._stack_dz = rs.cubeB.size[2] + rs.cubeA.size[2] + 0.01

    def plan(self) -> tuple[np.ndarray, float]:
        a = self.body_pos(self._a)
        step = self.pick(a, lift_to=self._carry_z)
        if step is not None:
            return step
        b = self.body_pos(self._b)
        offset = self.eef_pos() - a  # keep the grasp offset when placing A
        over = np.array([*b[:2], self._carry_z]) + np.array([*offset[:2], 0.0])
        place = b + np.array([0.0, 0.0, self._stack_dz]) + offset
        if self.phase == 4:  # carry over B
            if np.linalg.norm((self.eef_pos() - over)[:2]) < 0.01:
                self.next_phase()
            return over, CLOSE
        if self.phase == 5:  # lower onto B
            if self.near(place, 0.006) or self.timer > 30:
                self.next_phase()
            return place, CLOSE
        if self.phase == 6:  # let go
            if self.timer >= 6:
                self.next_phase()
            return self.eef_pos(), OPEN
        return self.eef_pos() + np.array([0.0, 0.0, 0.05]), OPEN


class PickPlaceCanExpert(RobosuiteExpert):
    """Grasp the can, carry it over its target bin quarter, lower, release, retreat."""

    # The 0.7 m carry leaves little of the 100 steps: start down sooner (the descent target
    # keeps correcting x-y, and the open fingers clear the can by 1.5 cm a side).
    align_tol = 0.02

    def setup(self) -> None:
        rs = self._rs
        self._can = rs.obj_body_id[rs.objects[rs.object_id].name]
        self._goal = np.array(rs.target_bin_placements[rs.object_id])
        self._carry_z = rs.bin2_pos[2] + 0.18

    def plan(self) -> tuple[np.ndarray, float]:
        can = self.body_pos(self._can)
        if self.phase == 3:
            # The carry (~0.7 m at the OSC's ~1.4 cm per step) is most of the 100-step budget:
            # lift and carry at once; per-axis saturation makes z rise as fast as y moves,
            # so the can clears the bins' walls long before it reaches them.
            self.next_phase()
        step = self.pick(can, lift_to=self._carry_z, grasp_dz=0.02)
        if step is not None:
            return step
        over = np.array([*self._goal[:2], self._carry_z])
        low = np.array([*self._goal[:2], self._rs.bin2_pos[2] + 0.15])
        if self.phase == 4:
            if np.linalg.norm((self.eef_pos() - over)[:2]) < 0.03:
                self.next_phase()
            return over, CLOSE
        if self.phase == 5:  # lower until the can hangs a few centimetres above the floor
            if abs(self.eef_pos()[2] - low[2]) < 0.015 or self.timer > 10:
                self.next_phase()
            return low, CLOSE
        if self.phase == 6:  # let go: the can drops the last few centimetres
            if self.timer >= 3:
                self.next_phase()
            return low, OPEN
        return np.array([*self.eef_pos()[:2], self._carry_z]), OPEN


class DoorExpert(RobosuiteExpert):
    """Grasp the handle bar from the front, turn it down to unlatch, pull the door open.

    The Panda hand is 0.2 m wide along its fingers' axis (the grip site's x axis), too wide
    to reach the bar from above beside the door, so the gripper first turns to point at the
    door with its fingers vertical, then closes on the bar from the front."""

    _TURN_DEPTH = 0.1  # target depth for pushing the grasped handle end down
    _LATCH_OPEN = 1.3  # handle angle (rad) at which the latch has left the frame (measured)
    #: how far ahead along the arc (rad) the pull aims: a gentle pull stays within what the
    #: fingers' friction holds along their length
    _PULL_STEP = 0.05
    _OPEN_ANGLE = 0.5  # pull until the hinge is at this angle (success: > 0.3 rad)

    def setup(self) -> None:
        rs, sim = self._rs, self._sim
        self._handle_site = rs.door_handle_site_id
        hinge = sim.model.joint_name2id(rs.door.joints[0])
        self._hinge_anchor = np.array(sim.data.xanchor[hinge])
        self._hinge_addr = rs.hinge_qpos_addr
        self._latch = sim.model.joint_name2id(rs.door.joints[1])
        panel = sim.model.geom_name2id(f"{rs.door.naming_prefix}panel")
        bar = sim.model.geom_name2id(f"{rs.door.naming_prefix}handle")
        normal = np.array(sim.data.geom_xmat[panel]).reshape(3, 3)[:, 1]  # its thin axis
        normal[2] = 0.0
        normal /= np.linalg.norm(normal)
        if normal @ (sim.data.geom_xpos[bar] - sim.data.geom_xpos[panel]) < 0:
            normal = -normal  # out of the door, towards the handle
        self._normal = normal
        z_axis = -normal  # the gripper points into the door
        start = self._eef_rot()
        candidates = [  # fingers (x axis) vertical, either way up; take the nearer
            np.column_stack([x, np.cross(z_axis, x), z_axis])
            for x in (np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, -1.0]))
        ]
        self._target_rot = min(candidates, key=lambda r: np.linalg.norm(axis_angle(r @ start.T)))
        self._start = self.eef_pos()

    def _about(self, joint: int, point: np.ndarray, angle: float) -> np.ndarray:
        """``point`` turned by ``angle`` about the joint's axis (Rodrigues)."""
        anchor = np.array(self._sim.data.xanchor[joint])
        k = np.array(self._sim.data.xaxis[joint])
        v = point - anchor
        c, s = np.cos(angle), np.sin(angle)
        return anchor + v * c + np.cross(k, v) * s + k * (k @ v) * (1 - c)

    def plan(self) -> tuple[np.ndarray, float]:
        handle = np.array(self._sim.data.site_xpos[self._handle_site])
        if self.phase == 0:  # turn towards the door on the way to 0.1 m in front of the bar
            self.next_phase()
        if self.phase == 1:
            front = handle + 0.1 * self._normal
            err = np.linalg.norm(axis_angle(self._target_rot @ self._eef_rot().T))
            if (self.near(front, 0.025) and err < 0.15) or self.timer > 30:
                self.next_phase()
            return front, OPEN
        deep = handle - 0.015 * self._normal  # the bar deep between the fingers
        if self.phase == 2:  # straight in
            if self.near(deep, 0.01) or self.timer > 15:
                self.next_phase()
            return deep, OPEN
        if self.phase == 3:
            if self.timer >= 5:
                self.next_phase()
                self._turn_to = deep - np.array([0.0, 0.0, self._TURN_DEPTH])
            return deep, CLOSE
        latch = float(self._sim.data.qpos[self._rs.handle_qpos_addr])
        if self.phase == 4:  # turn the handle down along its arc until the latch is free
            if latch > self._LATCH_OPEN or self.timer >= 25:
                self.next_phase()
                self._turn_to = self.eef_pos()
            ahead = min(latch + 0.4, self._LATCH_OPEN + 0.2) - latch
            return self._about(self._latch, self.eef_pos(), ahead), CLOSE
        # pull: aim a little further along the circle about the hinge than the handle is
        angle = float(self._sim.data.qpos[self._hinge_addr])
        radial = handle[:2] - self._hinge_anchor[:2]
        step = np.clip(self._OPEN_ANGLE - angle, 0.0, self._PULL_STEP)
        c, s = np.cos(step), np.sin(step)
        ahead = self._hinge_anchor[:2] + np.array([[c, -s], [s, c]]) @ radial
        return np.array([*ahead, self._turn_to[2]]), CLOSE


for _task, _cls in (
    ("StageGym/RobosuiteLift-v0", LiftExpert),
    ("StageGym/RobosuiteStack-v0", StackExpert),
    ("StageGym/RobosuitePickPlaceCan-v0", PickPlaceCanExpert),
    ("StageGym/RobosuiteDoor-v0", DoorExpert),
):
    register_expert(_task, _cls)
