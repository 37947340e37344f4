"""Scripted experts for the two Unitree G1 humanoid tasks, from privileged state.

ManiSkill ships no solution for its G1 tasks; these are ours. Each is a
:class:`~stagegym.experts.phases.PhaseMachine` over hand targets computed from the object
poses (read from the simulator, never from images): every agent step, the target of the
moving hand(s) advances at most a few centimetres from the *measured* hand position towards
the phase's goal, the damped least-squares IK of
:class:`~stagegym.experts.g1_kinematics.G1Kinematics` turns the target (tcp position plus
the direction of one or two palm axes) into joint targets, and
:func:`~stagegym.experts.g1_kinematics.joint_action` turns those into the
``pd_joint_delta_pos`` action.

Example:
    >>> import gymnasium as gym, stagegym
    >>> from stagegym.experts import get_expert
    >>> expert = get_expert("StageGym/HumanoidPlaceApple-v0")
    >>> env = gym.make("StageGym/HumanoidPlaceApple-v0", **expert.env_kwargs)
    >>> obs, info = env.reset(seed=0)
    >>> expert.reset(env.unwrapped)
    >>> phases = [expert.phase]
    >>> for _ in range(100):
    ...     obs, *_, info = env.step(expert.act(env.unwrapped, obs))
    ...     phases += [expert.phase] if expert.phase != phases[-1] else []
    >>> phases, info["success"]
    (['reach', 'approach', 'close', 'lift', 'carry', 'release', 'retract'], True)
    >>> env.close()
"""

from __future__ import annotations

from dataclasses import dataclass, field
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
from stagegym.experts.phases import Phase, PhaseMachine

__all__ = [
    "HumanoidPlaceAppleExpert",
    "HumanoidTransportBoxExpert",
]


def _position(pose: Any) -> np.ndarray:
    """World position of a ManiSkill pose (first sub-scene)."""
    return pose.p[0].detach().cpu().numpy().astype(float)


def _yaw(pose: Any) -> float:
    """Rotation about world z of a ManiSkill pose (first sub-scene)."""
    w, x, y, z = pose.q[0].detach().cpu().numpy().astype(float)
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def _yaw_rotation(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _step_towards(current: np.ndarray, goal: np.ndarray, max_step: float) -> np.ndarray:
    """``goal``, or the point ``max_step`` from ``current`` on the way there."""
    delta = goal - current
    dist = float(np.linalg.norm(delta))
    return goal if dist <= max_step else current + delta * (max_step / dist)


class _G1Expert:
    """What both experts share: the env kwargs and a kinematic model per ManiSkill env."""

    env_kwargs: ClassVar[dict[str, Any]] = {"obs_mode": "state", "cameras": ()}
    name = "stagegym-scripted"
    phases: PhaseMachine

    @property
    def phase(self) -> str:
        """The current phase's name."""
        return self.phases.name

    def _setup(self, env: StageEnv) -> Any:
        ms = env.unwrapped.maniskill_env
        if getattr(self, "_kin_env", None) is not ms:
            self.kin = G1Kinematics(ms)
            self._kin_env = ms
        return ms

    @staticmethod
    def _qpos(ms: Any) -> np.ndarray:
        return ms.agent.robot.get_qpos()[0].cpu().numpy().astype(float)


_ArmCommand = tuple[np.ndarray, np.ndarray]
"""PlaceApple's phase command: the right tcp's goal, joint targets of the other joints."""
_BodyCommand = tuple[np.ndarray, float]
"""TransportBox's phase command: joint targets (the fingers' are replaced) and the torso's."""


@dataclass(frozen=True)
class _AppleScene:
    """What the PlaceApple expert measures at an agent step (world frame)."""

    ms: Any
    q: np.ndarray
    apple: np.ndarray
    bowl: np.ndarray
    tcp: np.ndarray
    grasp: np.ndarray
    """The grasp point: the apple centre, raised by ``grasp_raise``."""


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
    (ManiSkill's success test). Each phase hands over to the next within the agent step.

    Example: see the module docstring.
    """

    grasp_raise = 0.006  # grasp point above the apple centre (m)
    standoff = 0.07  # pre-grasp distance along -n (m)
    carry_height = 0.10  # lift and carry the apple this much above the table (m)
    lost = 0.07  # apple this far from the tcp while lifting/carrying: grasp it again (m)
    speed = 0.04  # max target advance per agent step (m)
    #: an agent step that starts in one of these phases also holds the palm's orientation
    oriented_phases = ("reach", "approach", "close")

    def __init__(self) -> None:
        self.phases = PhaseMachine(
            [
                Phase("reach", self._reach, chain=True),
                Phase("approach", self._approach, chain=True),
                Phase("close", self._close, chain=True),
                Phase("lift", self._lift, chain=True),
                Phase("carry", self._carry, chain=True),
                Phase("release", self._release, chain=True),
                Phase("retract", self._retract),
            ]
        )

    def reset(self, env: StageEnv) -> None:
        """Fix the grasp orientation for this episode's apple and start at ``reach``."""
        ms = self._setup(env)
        q = self._qpos(ms)
        self.rest = q.copy()
        self.closed = q.copy()  # the rest posture with the right hand closed
        for joint, position in RIGHT_HAND_CLOSED.items():
            self.closed[joint] = position
        grasp = _position(ms.apple.pose) + np.array([0.0, 0.0, self.grasp_raise])
        q_grasp = self.kin.solve(q, [pos_task("right_tcp_link", grasp)], (TORSO, *RIGHT_ARM),
                                 iters=200)  # fmt: skip
        _, rot = self.kin.frame(q_grasp, "right_palm_link")
        self.normal, self.fingers_dir = rot[:, 1].copy(), rot[:, 0].copy()
        self.phases.reset()
        self.hold = np.zeros(3)
        self.last_tcp = np.zeros(3)

    def act(self, env: StageEnv, obs: dict[str, np.ndarray]) -> np.ndarray:
        """The next ``pd_joint_delta_pos`` action (the right arm moves, the rest holds)."""
        ms = self._setup(env)
        apple = _position(ms.apple.pose)
        scene = _AppleScene(
            ms=ms,
            q=self._qpos(ms),
            apple=apple,
            bowl=_position(ms.bowl.pose),
            tcp=_position(ms.agent.right_tcp.pose),
            grasp=apple + np.array([0.0, 0.0, self.grasp_raise]),
        )
        oriented = self.phase in self.oriented_phases
        if self.phase in ("lift", "carry") and np.linalg.norm(apple - scene.tcp) > self.lost:
            self.phases.start("reach")  # the apple slipped out: grasp it again
            goal, hand = self._pregrasp_point(scene), self.rest
        else:
            goal, hand = self.phases.step(scene)
        self.last_tcp = scene.tcp
        q_target = self._arm_target(scene, goal, oriented)
        for joint in (*LEFT_ARM, *range(N_BODY, N_JOINTS)):
            q_target[joint] = hand[joint]
        return joint_action(scene.q, q_target)

    # the phases: scene -> (command, done)
    def _reach(self, s: _AppleScene) -> tuple[_ArmCommand, bool]:
        goal = self._pregrasp_point(s)
        return (goal, self.rest), bool(np.linalg.norm(goal - s.tcp) < 0.015)

    def _approach(self, s: _AppleScene) -> tuple[_ArmCommand, bool]:
        # the fingers may brush the apple before the tcp is exactly there: close anyway
        dist = np.linalg.norm(s.grasp - s.tcp)
        stalled = np.linalg.norm(s.tcp - self.last_tcp) < 0.002
        done = bool(dist < 0.008 or (stalled and dist < 0.02))
        if done:
            self.hold = s.tcp
        return (s.grasp, self.rest), done

    def _close(self, s: _AppleScene) -> tuple[_ArmCommand, bool]:
        command = (self.hold, self.closed)
        # keep closing until ManiSkill's grasp test holds (lifting on a first brush of
        # contact lets the apple slip)
        grasped = bool(s.ms.get_info()["is_grasped"][0])
        done = (self.phases.t >= 4 and grasped) or self.phases.t >= 8
        if done:
            self.hold = s.tcp + np.array([0.0, 0.0, self.carry_height])
        return command, done

    def _lift(self, s: _AppleScene) -> tuple[_ArmCommand, bool]:
        return (self.hold, self.closed), bool(s.tcp[2] > self.hold[2] - 0.02)

    def _carry(self, s: _AppleScene) -> tuple[_ArmCommand, bool]:
        want = s.bowl + np.array([0.0, 0.0, self.carry_height])
        done = bool(np.linalg.norm((want - s.apple)[:2]) < 0.01)
        command = (s.tcp + (want - s.apple), self.closed)
        if done:
            self.hold = s.tcp
        return command, done

    def _release(self, s: _AppleScene) -> tuple[_ArmCommand, bool]:
        # the step that ends the carry still holds the fingers closed; they open after it
        hand = self.closed if self.phases.t == 0 else self.rest
        return (self.hold, hand), self.phases.t >= 3

    def _retract(self, s: _AppleScene) -> tuple[_ArmCommand, bool]:
        return (np.array([s.tcp[0], s.tcp[1], s.bowl[2] + 0.2]), self.rest), False

    def _pregrasp_point(self, s: _AppleScene) -> np.ndarray:
        return s.grasp - self.standoff * self.normal + np.array([0.0, 0.0, 0.03])

    def _arm_target(self, s: _AppleScene, goal: np.ndarray, oriented: bool) -> np.ndarray:
        """Joint targets that move the right tcp a step towards ``goal`` (torso and arm)."""
        target = _step_towards(s.tcp, goal, self.speed)
        tasks = [pos_task("right_tcp_link", target)]
        if oriented:
            tasks += [
                axis_task("right_palm_link", (0, 1, 0), self.normal, 0.3),
                axis_task("right_palm_link", (1, 0, 0), self.fingers_dir, 0.3),
            ]
        return self.kin.solve(s.q, tasks, (TORSO, *RIGHT_ARM))


@dataclass(frozen=True)
class _BoxScene:
    """What the TransportBox expert measures at an agent step (world frame)."""

    ms: Any
    q: np.ndarray
    box: np.ndarray
    box_yaw: float
    tcps: dict[str, np.ndarray]
    """``"left"``/``"right"`` -> tcp position."""


@dataclass(frozen=True)
class _Grip:
    """Where the squeeze first held the box."""

    targets: dict[str, Any] = field(default_factory=dict)
    """Each side's tcp and palm normal then, and the fingers' direction (``"fingers"``)."""
    torso: float = 0.0
    box_z: float = 0.0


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
      inside the faces, the blocked arms press the box (the shoulders may roll in past the
      torso-collision guard now);
    - ``lift`` 10 cm (clears the destination table's edge): targets 3 cm inside of and up to
      3 cm above the measured tcps; ``turn``: arms frozen at the last lift targets, the
      torso turned by at most ``turn_step`` per step until the box lies at +y (over the
      destination table); ``lower`` to the grasp height; ``release``: tcps 8 cm outside the
      faces again; ``clear``: hands 15 cm up.

    ``face``, ``lift`` and ``turn`` hand over to the next phase within the agent step.
    Known failure: boxes far (> ~0.42 m from the torso axis) and turned by ~30 degrees, whose
    far face the hand reaches only at its edge, slip out during the lift or the turn.

    Example: as for :class:`HumanoidPlaceAppleExpert` (module docstring).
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
    #: phases in which the box keeps the hands from the torso: the shoulders may roll in
    holding_phases = ("squeeze", "lift", "lower")

    def __init__(self) -> None:
        self.phases = PhaseMachine(
            [
                Phase("raise", self._raise),
                Phase("face", self._face, chain=True),
                Phase("pregrasp", self._pregrasp),
                Phase("descend", self._descend),
                Phase("squeeze", self._squeeze),
                Phase("lift", self._lift, chain=True),
                Phase("turn", self._turn, chain=True),
                Phase("lower", self._lower),
                Phase("release", self._release),
                Phase("clear", self._clear),
            ]
        )

    def reset(self, env: StageEnv) -> None:
        """Plan the pregrasp posture for this episode's box and start at ``raise``."""
        ms = self._setup(env)
        self.rest = self._qpos(ms)
        self.phases.reset()
        self.torso_axis = self.kin.base_p[:2].copy()
        box, box_yaw = _position(ms.box.pose), _yaw(ms.box.pose)
        # square to the box: the robot's left-right axis along the box's long (x) axis
        self.nominal = self.rest.copy()
        self.nominal[:N_BODY] = self.posture
        self.nominal[TORSO] = box_yaw - np.pi / 2
        # the pregrasp posture, solved once from the nominal one (the arms start raised
        # sideways, far from it: closed-loop IK from there finds elbow-up solutions)
        targets = self._hand_targets(box, box_yaw, -self.standoff)
        self.q_pre = self._plan(targets, box)
        self.torso_goal = self.q_pre[TORSO]
        self.grip = _Grip()
        self.last_tcps: dict[str, np.ndarray] = {}
        self.hold = self.rest.copy()

    def act(self, env: StageEnv, obs: dict[str, np.ndarray]) -> np.ndarray:
        """The next ``pd_joint_delta_pos`` action (torso and arms move, the fingers hold)."""
        ms = self._setup(env)
        scene = _BoxScene(
            ms=ms,
            q=self._qpos(ms),
            box=_position(ms.box.pose),
            box_yaw=_yaw(ms.box.pose),
            tcps={s: _position(getattr(ms.agent, f"{s}_tcp").pose) for s in ("left", "right")},
        )
        q_target, torso = self.phases.step(scene)
        q_target[TORSO] = torso
        q_target[N_BODY:] = self.rest[N_BODY:]
        return joint_action(scene.q, q_target)

    # the phases: scene -> (command, done)
    def _raise(self, s: _BoxScene) -> tuple[_BodyCommand, bool]:
        # the hands start beside the shoulders, the right one just above the box: lift both
        # clear of it before the torso turns
        up = [pos_task(f"{side}_tcp_link", [*tcp[:2], self.high]) for side, tcp in s.tcps.items()]
        q_target = self.kin.solve(s.q, up, (*LEFT_ARM, *RIGHT_ARM))
        done = bool(min(tcp[2] for tcp in s.tcps.values()) > self.high - 0.03)
        if done:
            self.hold = q_target.copy()
        return (q_target, s.q[TORSO]), done

    def _face(self, s: _BoxScene) -> tuple[_BodyCommand, bool]:
        done = bool(abs(s.q[TORSO] - self.torso_goal) < 0.1)
        return (self.hold.copy(), self.torso_goal), done

    def _pregrasp(self, s: _BoxScene) -> tuple[_BodyCommand, bool]:
        reached = np.abs(s.q[:N_BODY] - self.q_pre[:N_BODY]).max() < 0.05
        return (self.q_pre.copy(), self.torso_goal), bool(reached or self.phases.t > 12)

    def _descend(self, s: _BoxScene) -> tuple[_BodyCommand, bool]:
        targets = self._hand_targets(s.box, s.box_yaw, -self.standoff)
        q_target = self._arms(s, targets)
        # the IK leaves a few cm for the far boxes: go on once the hands stop
        error = max(np.linalg.norm(targets[side][0] - s.tcps[side]) for side in s.tcps)
        done = error < 0.02 or self._stalled(s.tcps) or self.phases.t > 8
        return (q_target, self.torso_goal), bool(done)

    def _squeeze(self, s: _BoxScene) -> tuple[_BodyCommand, bool]:
        targets = self._hand_targets(s.box, s.box_yaw, self.squeeze)
        q_target = self._arms(s, targets)
        done = bool(s.ms.get_info()["box_grasped"][0]) or self.phases.t > 8
        if done:
            grip = {side: (s.tcps[side], targets[side][1]) for side in s.tcps}
            self.grip = _Grip({**grip, "fingers": targets["fingers"]}, s.q[TORSO], s.box[2])
        return (q_target, self.torso_goal), done

    def _lift(self, s: _BoxScene) -> tuple[_BodyCommand, bool]:
        rise = float(np.clip(self.grip.box_z + self.lift - s.box[2], 0.0, 0.03))
        q_target = self._arms(s, self._push_targets(s.tcps, 0.0, self.push, rise))
        self.hold = q_target.copy()
        done = s.box[2] > self.grip.box_z + self.lift - 0.01 or self.phases.t > 10
        return (q_target, self.torso_goal), bool(done)

    def _turn(self, s: _BoxScene) -> tuple[_BodyCommand, bool]:
        rel = s.box[:2] - self.torso_axis
        remaining = np.pi / 2 - np.arctan2(rel[1], rel[0])
        torso = s.q[TORSO] + float(np.clip(remaining, -self.turn_step, self.turn_step))
        return (self.hold.copy(), torso), bool(abs(remaining) < 0.05)

    def _lower(self, s: _BoxScene) -> tuple[_BodyCommand, bool]:
        drop = float(np.clip(self.grip.box_z - s.box[2], -0.02, 0.0))
        targets = self._push_targets(s.tcps, s.q[TORSO] - self.grip.torso, self.push, drop)
        q_target = self._arms(s, targets)
        done = s.box[2] < self.grip.box_z + 0.004 or self.phases.t > 8
        return (q_target, s.q[TORSO]), bool(done)

    def _release(self, s: _BoxScene) -> tuple[_BodyCommand, bool]:
        targets = self._grip_targets(0.0, s.q[TORSO] - self.grip.torso, -self.standoff)
        return (self._arms(s, targets), s.q[TORSO]), self.phases.t > 6

    def _clear(self, s: _BoxScene) -> tuple[_BodyCommand, bool]:
        targets = self._grip_targets(0.15, s.q[TORSO] - self.grip.torso, -self.standoff)
        return (self._arms(s, targets), s.q[TORSO]), False

    def _hand_targets(self, centre: np.ndarray, yaw: float, inset: float) -> dict[str, Any]:
        """Tcp targets (world) and palm normals for a box at ``centre``/``yaw``, and the
        fingers' direction; ``inset``: how far the palms go inside the end faces (negative:
        outside)."""
        rot = _yaw_rotation(yaw)
        box_x, box_y = rot[:, 0], rot[:, 1]
        _, y, z = self.grasp_local
        out: dict[str, Any] = {"fingers": -box_y}
        for side, sign in (("left", 1.0), ("right", -1.0)):
            x = sign * (self.grasp_local[0] - self.palm_to_tcp - inset)
            out[side] = (centre + rot @ np.array([x, y, z]), -sign * box_x)
        return out

    def _plan(self, targets: dict[str, Any], box: np.ndarray) -> np.ndarray:
        """The pregrasp posture: IK from the nominal posture with the torso square to the
        box, facing its centre and half way between; the one nearest the targets."""
        rel = box[:2] - self.torso_axis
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
        """Whether neither tcp moved since the last call (which is this one's baseline)."""
        last, self.last_tcps = self.last_tcps, tcps
        return self.phases.t > 1 and all(np.linalg.norm(tcps[s] - last[s]) < 0.003 for s in tcps)

    def _push_targets(
        self, tcps: dict[str, np.ndarray], turn: float, push: float, dz: float
    ) -> dict[str, Any]:
        """Each tcp ``push`` m further in along its grasp-time palm normal (turned by
        ``turn``) and ``dz`` higher than it is now: a steady squeeze that moves the box.
        (Targets fixed at the grasp-time tcps instead drop the box more often.)"""
        rot = _yaw_rotation(turn)
        moved: dict[str, Any] = {"fingers": rot @ self.grip.targets["fingers"]}
        for side in ("left", "right"):
            normal = rot @ self.grip.targets[side][1]
            moved[side] = (tcps[side] + push * normal + np.array([0.0, 0.0, dz]), normal)
        return moved

    def _grip_targets(self, dz: float, turn: float, inset: float) -> dict[str, Any]:
        """The tcps where they first pressed the box, ``inset`` m further in along their
        palm normals (negative: out), turned by ``turn`` about the torso axis and raised by
        ``dz`` (where the hands let go of the box)."""
        rot = _yaw_rotation(turn)
        axis = np.array([*self.torso_axis, 0.0])
        moved: dict[str, Any] = {"fingers": rot @ self.grip.targets["fingers"]}
        for side in ("left", "right"):
            p, normal = self.grip.targets[side]
            p = p + inset * normal
            moved[side] = (axis + rot @ (p - axis) + np.array([0.0, 0.0, dz]), rot @ normal)
        return moved

    def _arms(self, s: _BoxScene, targets: dict[str, Any]) -> np.ndarray:
        """Closed-loop IK over both arms towards ``targets`` from the measured tcps."""
        inward = self.inward_roll if self.phase in self.holding_phases else 0.0
        return self._solve(targets, s.q, tcps=s.tcps, inward_roll=inward)

    def _solve(
        self,
        targets: dict[str, Any],
        q: np.ndarray,
        *,
        lift: float = 0.0,
        tcps: dict[str, np.ndarray] | None = None,
        iters: int = 12,
        inward_roll: float = 0.0,
    ) -> np.ndarray:
        """IK for both hands; with the measured ``tcps`` (closed loop) each tcp target is at
        most ``speed`` from its tcp and the torso stays put, else the torso moves too."""
        tasks = []
        for side in ("left", "right"):
            goal, normal = targets[side]
            target = goal + np.array([0.0, 0.0, lift])
            if tcps is not None:
                target = _step_towards(tcps[side], target, self.speed)
            # the left palm's normal is its -y axis, the right palm's its +y axis
            local_normal = (0, -1, 0) if side == "left" else (0, 1, 0)
            tasks += [
                pos_task(f"{side}_tcp_link", target),
                axis_task(f"{side}_palm_link", local_normal, normal, 0.3),
                axis_task(f"{side}_palm_link", (1, 0, 0), targets["fingers"], self.fingers_weight),
            ]
        closed_loop = tcps is not None
        joints = (*LEFT_ARM, *RIGHT_ARM) if closed_loop else (TORSO, *LEFT_ARM, *RIGHT_ARM)
        return self.kin.solve(
            q,
            tasks,
            joints,
            iters=iters,
            posture=self.nominal,
            inward_roll=inward_roll,
            max_step=0.3 if closed_loop else 0.1,
        )


register_expert("StageGym/HumanoidPlaceApple-v0", HumanoidPlaceAppleExpert)
register_expert("StageGym/HumanoidTransportBox-v0", HumanoidTransportBoxExpert)
