"""Scripted experts for the two Unitree G1 humanoid tasks, from privileged state.

ManiSkill ships no solution for its G1 tasks; these are ours. Both are phase machines over
hand targets computed from the object poses (read from the simulator, never from images):

- every agent step, the target of the moving hand(s) advances at most a few centimetres
  from the *measured* hand position towards the phase's goal, a damped least-squares
  inverse kinematics on SAPIEN's Pinocchio model of the robot turns the target (tcp position
  plus the direction of one or two palm axes) into joint targets, and
- :func:`joint_action` turns joint targets into the ``pd_joint_delta_pos`` action.

The robot's kinematics and joint tables live in :mod:`stagegym.experts.g1_kinematics`;
``G1Kinematics`` and ``joint_action`` are re-exported here.

Measured success over seeds 0..49 (``stagegym demos generate HumanoidPlaceApple
HumanoidTransportBox -n 50 --report``): PlaceApple 50/50, TransportBox 44/50.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from stagegym.core import StageEnv
from stagegym.experts import register_expert
from stagegym.experts.g1_kinematics import (
    LEFT_ARM,
    N_BODY,
    N_JOINTS,
    RIGHT_ARM,
    RIGHT_HAND_CLOSED,
    TORSO,
    G1Kinematics,
    axis_task,
    joint_action,
    pos_task,
)

__all__ = [
    "G1Kinematics",
    "HumanoidPlaceAppleExpert",
    "HumanoidTransportBoxExpert",
    "joint_action",
]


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
    two fingers; ``close`` the right fingers and thumb (at least 4 steps, until ManiSkill's
    ``is_grasped`` holds, at most 8); ``lift`` 10 cm; ``carry`` the (measured) apple to above
    the bowl (an apple that slips out on the way sends the hand back to ``reach``);
    ``release`` (open the hand); ``retract`` the hand straight up, above bowl + 0.125 m
    (ManiSkill's success test).
    """

    grasp_raise = 0.006  # grasp point above the apple centre (m); 0.012: 48 of 50 seeds
    standoff = 0.07  # pre-grasp distance along -n (m)
    carry_height = 0.10  # lift and carry the apple this much above the table (m)
    lost = 0.07  # apple this far from the tcp while lifting/carrying: grasp it again (m)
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
        if self.phase in ("lift", "carry") and np.linalg.norm(apple - tcp) > self.lost:
            self.phase, self.t = "reach", 0  # the apple slipped out: grasp it again
            goal = grasp - self.standoff * self.normal + np.array([0.0, 0.0, 0.03])
        if self.phase == "close":
            goal, hand = self.hold, closed
            # keep closing until ManiSkill's grasp test holds (lifting on a first brush of
            # contact let the apple slip, measured on 2 of 50 seeds)
            grasped = bool(ms.get_info()["is_grasped"][0])
            if (self.t >= 4 and grasped) or self.t >= 8:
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


def _yaw_rot(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _yaw(pose: Any) -> float:
    w, x, y, z = pose.q[0].detach().cpu().numpy().astype(float)
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


class HumanoidTransportBoxExpert(_G1Expert):
    """TransportBox: squeeze the box between both palms, lift, turn, set it down, let go.

    The grasp targets live in the box's frame: each tcp at an end face of the box (box x =
    +-0.18 m: left hand at +x, right at -x), ``grasp_local`` towards the robot (the far
    half of the box is out of the arms' ~0.38 m reach) and a little above the box centre
    (ManiSkill's grasp test wants the tcps below its grasp points + 4 cm), the palm normal
    along the inward face normal, the fingers pointing away from the robot. Phases:

    - ``raise`` both hands to 1.08 m (the right one starts just above the box), ``face``:
      turn the torso with the arms frozen;
    - ``pregrasp``: joint-space move to a posture planned at reset (IK over torso and both
      arms from a hands-forward posture, three torso starts: square to the box, facing its
      centre, half way) with the tcps 8 cm outside the faces and 12 cm up;
    - ``descend`` (closed-loop IK over the arms, torso held), ``squeeze``: tcp targets 3 cm
      inside the faces, the blocked arms press the box (~100-150 N per hand; the shoulders
      may roll in past the torso-collision guard now);
    - ``lift`` 10 cm (clears the destination table's edge): targets 3 cm inside of and up to
      3 cm above the measured tcps; ``turn``: arms frozen at the last lift targets, the
      torso turned by at most ``turn_step`` per step until the box lies at +y (over the
      destination table); ``lower`` to the grasp height; ``release``: tcps 8 cm outside the
      faces again; ``clear``: hands 15 cm up.

    Failures (measured over seeds 0..49): boxes far (> ~0.42 m from the torso axis) and
    turned by ~30 degrees, whose far face the hand reaches only at its edge: the box slips
    out during the lift or the turn.
    """

    #: tcp target in the box frame at the +x face (the right hand mirrors x): close to the
    #: box's near edge (y = 0.12) and high, so both arms reach (they are ~0.38 m long)
    grasp_local = np.array([0.18, 0.09, 0.035])
    palm_to_tcp = 0.035  # the tcp lies this far in front of the palm, along its normal (m)
    standoff = 0.08
    squeeze = 0.03
    push = 0.03  # while holding, each tcp target lies this far inside the box (m)
    lift = 0.10  # clears the destination table's edge with the box tilted a little
    turn_step = 0.15  # max torso turn commanded per agent step while carrying (rad)
    speed = 0.05
    #: arm posture the IK leans towards: both hands forward and down, palms facing
    posture = np.array([0.0, -0.1, -0.1, 0.6, -0.6, -0.1, 0.1, 0.4, 0.4, -0.6, 0.6])
    above = 0.12  # pregrasp height above the grasp points (m)
    high = 1.08  # tcp height while the torso first turns to the box (m)
    fingers_weight = 0.15  # IK weight of the fingers' direction (the palm normal's: 0.3)
    inward_roll = 0.5  # shoulder roll allowed past the collision guard while squeezing (rad)

    def reset(self, env: StageEnv) -> None:
        ms = self._setup(env)
        self.rest = self._qpos(ms)
        self.phase = "raise"
        self.t = 0
        self.torso_axis = self.kin.base_p[:2].copy()
        box_p, box_yaw = _p(ms.box.pose), _yaw(ms.box.pose)
        # square to the box: the robot's left-right axis along the box's long (x) axis
        self.nominal = self.rest.copy()
        self.nominal[:N_BODY] = self.posture
        self.nominal[TORSO] = box_yaw - np.pi / 2
        # the pregrasp posture, solved once from the nominal one (the arms start raised
        # sideways, far from it: closed-loop IK from there finds elbow-up solutions)
        targets = self._hand_targets(box_p, box_yaw, -self.standoff)
        self.q_pre = self._plan(targets, box_p)
        self.torso_goal = self.q_pre[TORSO]
        self.grip: tuple[dict[str, Any], float, float] = ({}, 0.0, 0.0)
        self.last_tcps: dict[str, np.ndarray] = {}
        self.hold = self.rest.copy()

    def _hand_targets(self, centre: np.ndarray, yaw: float, inset: float) -> dict[str, Any]:
        """Tcp targets (world) and palm normals for a box at ``centre``/``yaw``, and the
        fingers' direction; ``inset``: how far the palms go inside the end faces (negative:
        outside)."""
        rot = _yaw_rot(yaw)
        box_x, box_y = rot[:, 0], rot[:, 1]
        _, y, z = self.grasp_local
        out: dict[str, Any] = {"fingers": -box_y}
        for side, sign in (("left", 1.0), ("right", -1.0)):
            x = sign * (self.grasp_local[0] - self.palm_to_tcp - inset)
            out[side] = (centre + rot @ np.array([x, y, z]), -sign * box_x)
        return out

    def _plan(self, targets: dict[str, Any], box_p: np.ndarray) -> np.ndarray:
        """The pregrasp posture: IK from the nominal posture with the torso square to the
        box, facing its centre and half way between; the one nearest the targets."""
        rel = box_p[:2] - self.torso_axis
        square, facing = self.nominal[TORSO], float(np.arctan2(rel[1], rel[0]))
        best, best_err = self.nominal, np.inf
        for torso in (square, facing, (square + facing) / 2):
            start = self.nominal.copy()
            start[TORSO] = torso
            q = self._solve(targets, start, lift=self.above, iters=200)
            up = np.array([0.0, 0.0, self.above])
            err = sum(
                np.linalg.norm(self.kin.frame(q, f"{s}_tcp_link")[0] - targets[s][0] - up)
                for s in ("left", "right")
            )
            if err < best_err:
                best, best_err = q, err
        return best

    def _stalled(self, tcps: dict[str, np.ndarray]) -> bool:
        last, self.last_tcps = self.last_tcps, tcps
        return self.t > 1 and all(np.linalg.norm(tcps[s] - last[s]) < 0.003 for s in tcps)

    def _push_targets(
        self, tcps: dict[str, np.ndarray], turn: float, push: float, dz: float
    ) -> dict[str, Any]:
        """Each tcp ``push`` m further in along its grasp-time palm normal (turned by
        ``turn``) and ``dz`` higher than it is now: a steady squeeze that moves the box.
        (Measured: targets fixed at the grasp-time tcps instead drop the box more often,
        36 vs 43 of 50 seeds.)"""
        targets, _, _ = self.grip
        rot = _yaw_rot(turn)
        moved: dict[str, Any] = {"fingers": rot @ targets["fingers"]}
        for side in ("left", "right"):
            normal = rot @ targets[side][1]
            moved[side] = (tcps[side] + push * normal + np.array([0.0, 0.0, dz]), normal)
        return moved

    def _grip_targets(self, dz: float, turn: float, inset: float) -> dict[str, Any]:
        """The tcps where they first pressed the box, ``inset`` m further in along their
        palm normals (negative: out), turned by ``turn`` about the torso axis and raised by
        ``dz`` (where the hands let go of the box)."""
        grip, _, _ = self.grip
        rot = _yaw_rot(turn)
        axis = np.array([*self.torso_axis, 0.0])
        moved: dict[str, Any] = {"fingers": rot @ grip["fingers"]}
        for side in ("left", "right"):
            p, normal = grip[side]
            p = p + inset * normal
            moved[side] = (axis + rot @ (p - axis) + np.array([0.0, 0.0, dz]), rot @ normal)
        return moved

    def _solve(
        self,
        targets: dict[str, Any],
        q: np.ndarray,
        *,
        lift: float = 0.0,
        ms: Any = None,
        iters: int = 12,
        inward_roll: float = 0.0,
    ) -> np.ndarray:
        """IK for both hands; with ``ms`` (closed loop) each tcp target is at most
        ``speed`` from the measured tcp and the torso stays put, else the torso moves too."""
        tasks = []
        for side in ("left", "right"):
            goal, normal = targets[side]
            target = goal + np.array([0.0, 0.0, lift])
            if ms is not None:
                tcp = _p(getattr(ms.agent, f"{side}_tcp").pose)
                target = _step_towards(tcp, target, self.speed)
            # the left palm's normal is its -y axis, the right palm's its +y axis
            local_normal = (0, -1, 0) if side == "left" else (0, 1, 0)
            tasks += [
                pos_task(f"{side}_tcp_link", target),
                axis_task(f"{side}_palm_link", local_normal, normal, 0.3),
                axis_task(f"{side}_palm_link", (1, 0, 0), targets["fingers"], self.fingers_weight),
            ]
        joints = (*LEFT_ARM, *RIGHT_ARM) if ms is not None else (TORSO, *LEFT_ARM, *RIGHT_ARM)
        return self.kin.solve(
            q,
            tasks,
            joints,
            iters=iters,
            posture=self.nominal,
            inward_roll=inward_roll,
            max_step=0.3 if ms is not None else 0.1,
        )

    def _arms(
        self, ms: Any, q: np.ndarray, targets: dict[str, Any], lift: float = 0.0
    ) -> np.ndarray:
        # squeezing: the box keeps the hands from the torso, the shoulders may roll in
        inward = self.inward_roll if self.phase in ("squeeze", "lift", "lower") else 0.0
        return self._solve(targets, q, lift=lift, ms=ms, inward_roll=inward)

    def act(self, env: StageEnv, obs: dict[str, np.ndarray]) -> np.ndarray:
        ms = self._setup(env)
        q = self._qpos(ms)
        box_p, box_yaw = _p(ms.box.pose), _yaw(ms.box.pose)
        tcps = {s: _p(getattr(ms.agent, f"{s}_tcp").pose) for s in ("left", "right")}
        self.t += 1

        def err(targets: dict[str, Any], lift: float = 0.0) -> float:
            up = np.array([0.0, 0.0, lift])
            return max(np.linalg.norm(targets[s][0] + up - tcps[s]) for s in ("left", "right"))

        torso = self.torso_goal
        q_target = None
        if self.phase == "raise":
            # the hands start beside the shoulders, the right one just above the box: lift
            # both clear of it before the torso turns
            torso = q[TORSO]
            q_target = self.kin.solve(
                q,
                [pos_task(f"{s}_tcp_link", [*tcps[s][:2], self.high]) for s in tcps],
                (*LEFT_ARM, *RIGHT_ARM),
            )
            if min(tcps[s][2] for s in tcps) > self.high - 0.03:
                self.phase, self.t = "face", 0
                self.hold = q_target.copy()
        elif self.phase == "face":
            q_target = self.hold.copy()
            if abs(q[TORSO] - self.torso_goal) < 0.1:
                self.phase, self.t = "pregrasp", 0
        if self.phase == "pregrasp":
            q_target = self.q_pre.copy()
            if np.abs(q[:N_BODY] - self.q_pre[:N_BODY]).max() < 0.05 or self.t > 12:
                self.phase, self.t = "descend", 0
        elif self.phase == "descend":
            targets = self._hand_targets(box_p, box_yaw, -self.standoff)
            q_target = self._arms(ms, q, targets)
            # the IK leaves a few cm for the far boxes: go on once the hands stop
            if err(targets) < 0.02 or self._stalled(tcps) or self.t > 8:
                self.phase, self.t = "squeeze", 0
        elif self.phase == "squeeze":
            targets = self._hand_targets(box_p, box_yaw, self.squeeze)
            q_target = self._arms(ms, q, targets)
            if bool(ms.get_info()["box_grasped"][0]) or self.t > 8:
                self.phase, self.t = "lift", 0
                grip = {s: (tcps[s], targets[s][1]) for s in tcps}
                self.grip = ({**grip, "fingers": targets["fingers"]}, q[TORSO], box_p[2])
        elif self.phase == "lift":
            rise = float(np.clip(self.grip[2] + self.lift - box_p[2], 0.0, 0.03))
            q_target = self._arms(ms, q, self._push_targets(tcps, 0.0, self.push, rise))
            self.hold = q_target.copy()
            if box_p[2] > self.grip[2] + self.lift - 0.01 or self.t > 10:
                self.phase, self.t = "turn", 0
        if self.phase == "turn":
            rel = box_p[:2] - self.torso_axis
            remaining = np.pi / 2 - np.arctan2(rel[1], rel[0])
            torso = q[TORSO] + float(np.clip(remaining, -self.turn_step, self.turn_step))
            q_target = self.hold.copy()
            if abs(remaining) < 0.05:
                self.phase, self.t = "lower", 0
        if self.phase == "lower":
            torso = q[TORSO]
            drop = float(np.clip(self.grip[2] - box_p[2], -0.02, 0.0))
            targets = self._push_targets(tcps, q[TORSO] - self.grip[1], self.push, drop)
            q_target = self._arms(ms, q, targets)
            if box_p[2] < self.grip[2] + 0.004 or self.t > 8:
                self.phase, self.t = "release", 0
        elif self.phase == "release":
            torso = q[TORSO]
            targets = self._grip_targets(0.0, q[TORSO] - self.grip[1], -self.standoff)
            q_target = self._arms(ms, q, targets)
            if self.t > 6:
                self.phase, self.t = "clear", 0
        elif self.phase == "clear":
            torso = q[TORSO]
            targets = self._grip_targets(0.15, q[TORSO] - self.grip[1], -self.standoff)
            q_target = self._arms(ms, q, targets)
        q_target[TORSO] = torso
        q_target[N_BODY:] = self.rest[N_BODY:]
        return joint_action(q, q_target)


register_expert("StageGym/HumanoidPlaceApple-v0", HumanoidPlaceAppleExpert)
register_expert("StageGym/HumanoidTransportBox-v0", HumanoidTransportBoxExpert)
