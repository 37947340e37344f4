"""Gymnasium-Robotics tasks: FrankaKitchen (four kitchen subtasks) and FetchPickAndPlace.

Both are MuJoCo envs of ``gymnasium-robotics`` 1.4, built directly from their classes (no
``gym.make``, so none of their ``TimeLimit``/order-enforcing wrappers; StageGym's horizon
rules) and rendered by our own :class:`~stagegym.envs._mujoco.CameraRenderer` on their model:
fast settings that no reset can undo, images upright, one GL context per env. The
simulators' own renderers (gymnasium's ``MujocoRenderer``) are never asked for a frame, so
they never make a context.

``gymnasium_robotics`` prints a notice about the Adroit envs' rewards to stderr when it is
imported; it does not concern these tasks and is swallowed.
"""

from __future__ import annotations

import contextlib
import io
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from stagegym.envs import _mujoco
from stagegym.specs import TASKS

__all__ = ["FetchPickAndPlace", "FrankaKitchen", "RoboticsTask"]


def _import_quietly(module: str) -> Any:
    import importlib

    with contextlib.redirect_stderr(io.StringIO()):
        return importlib.import_module(module)


# This module is imported only when one of its tasks is made (an entry point); the base
# class's simulator check imports the package next, and its import-time notice goes here.
with contextlib.suppress(ImportError):
    _import_quietly("gymnasium_robotics")


def _subtree_geoms(model: Any, body_name: str) -> frozenset[int]:
    root = model.body(body_name).id
    bodies = {root}
    for b in range(model.nbody):  # parents precede children in MuJoCo's body order
        if model.body_parentid[b] in bodies and b != 0:
            bodies.add(b)
    return frozenset(g for g in range(model.ngeom) if model.geom_bodyid[g] in bodies)


def _both_touch(data: Any, target: frozenset[int], fingers: list[frozenset[int]]) -> bool:
    """Each finger geom set has a contact (penetration distance <= 0) with ``target``."""
    n = data.ncon
    touching = [False] * len(fingers)
    contact = data.contact
    for a, b, dist in zip(contact.geom1[:n], contact.geom2[:n], contact.dist[:n], strict=True):
        if dist > 0.0:
            continue
        if a in target:
            other = b
        elif b in target:
            other = a
        else:
            continue
        for i, finger in enumerate(fingers):
            touching[i] |= other in finger
    return all(touching)


# PCG64's state is two 128-bit integers plus a buffered 32-bit draw: stored as 32-bit chunks,
# each exactly a float64, so that a saved sim state continues the same noise sequence
_WORDS = 4


def _rng_state(rng: np.random.Generator) -> np.ndarray:
    st = rng.bit_generator.state
    words = []
    for value in (st["state"]["state"], st["state"]["inc"]):
        words += [(value >> (32 * i)) & 0xFFFFFFFF for i in range(_WORDS)]
    words += [st["has_uint32"], st["uinteger"]]
    return np.asarray(words, dtype=np.float64)


def _set_rng_state(rng: np.random.Generator, value: np.ndarray) -> None:
    words = [int(v) for v in value]
    state, inc = (sum(w << (32 * i) for i, w in enumerate(words[k : k + _WORDS])) for k in (0, 4))
    rng.bit_generator.state = {
        "bit_generator": "PCG64",
        "state": {"state": state, "inc": inc},
        "has_uint32": words[8],
        "uinteger": words[9],
    }


_RNG_SIZE = 2 * _WORDS + 2


class RoboticsTask(_mujoco.MujocoStageEnv):
    """Base of the Gymnasium-Robotics tasks (see the module docstring).

    Extra keyword: ``render_quality`` -- ``"fast"`` (default: MSAA, shadows and reflections
    off) or ``"default"`` (the model's own settings, as gymnasium's renderer draws them).
    """

    #: StageGym camera name -> model camera name (or a key of ``free_cameras``)
    camera_map: ClassVar[dict[str, str]]
    #: views with no model camera: name -> free-camera fields (see CameraRenderer)
    free_cameras: ClassVar[dict[str, dict[str, Any]]] = {}
    #: whether view culling pays for this model's cameras
    cull: ClassVar[bool] = True

    @property
    def model(self) -> Any:
        return self._model

    @property
    def data(self) -> Any:
        return self._data

    def _camera_renderer(self) -> _mujoco.CameraRenderer:
        # Made at the first frame, not at construction: AsyncVectorEnv builds a throwaway env
        # in the parent process before forking its workers (see _mujoco's docstring).
        if self._renderer is None:
            self._renderer = _mujoco.CameraRenderer(
                self._model,
                self._data,
                self.image_size,
                self.image_size,
                quality=self.render_quality,
                cull=self.cull,
                owner=self.task.id,
                free_cameras=self.free_cameras,
            )
        return self._renderer

    def _sim_render_cameras(self) -> Mapping[str, np.ndarray]:
        renderer = self._camera_renderer()
        return {cam: renderer.render(self.camera_map[cam]) for cam in self.cameras}

    def _sim_render_front(self) -> np.ndarray:
        return self._camera_renderer().render(self.camera_map["front"])


# ----------------------------------------------------------------------------- Fetch
_FETCH_FINGERS = ("robot0:l_gripper_finger_link", "robot0:r_gripper_finger_link")
#: height above its resting height (Fetch's ``height_offset``) at which the object is lifted
LIFT_HEIGHT = 0.03


class FetchPickAndPlace(RoboticsTask):
    """Gymnasium-Robotics ``FetchPickAndPlace-v4``: pick a block up and bring it to a goal.

    Fetch's mocap arm: action ``(dx, dy, dz, grip)`` in [-1, 1], 5 cm of end-effector target
    motion per unit per step (gripper orientation fixed, pointing down), ``grip`` the finger
    position command (+1 open, -1 closed). One agent step is one Fetch step (20 MuJoCo
    substeps, 0.04 s; action repeat 1), 100 agent steps (Fetch's own limit is 50).
    ``proprio`` (10) = gripper position (3), gripper linear velocity (3, per Fetch step as
    Fetch reports it), finger joint positions (2) and velocities (2): Fetch's observation
    entries 0-2, 20-22, 9-10, 23-24. ``goal`` (3) = the goal position, which is also drawn
    in the scene (the red sphere; a goal in the air is hard to place from one image).
    ``state`` (28) = Fetch's full 25-dim observation (object pose, velocities, relative
    position, ...) + the goal. Camera ``front`` is the model's ``external_camera_0``, over the
    far side of the table looking at the robot. ``reward_mode="dense"`` is Fetch's dense
    reward, minus the object-to-goal distance.

    **Task Description:** grasp the black block on the table, lift it and hold it at the goal
    (the red sphere), which is on the table or up to 0.45 m above it.

    **Randomizations:** Fetch's own, from the episode seed: block x, y uniform within
    0.15 m of the gripper's start x, y (redrawn until at least 0.1 m from it); goal x, y
    uniform within 0.15 m of the gripper's start, its z on the table, or with probability
    0.5 uniform in [0, 0.45] m above it.

    **Success Conditions:** Fetch's ``is_success``: the block's centre within 0.05 m of the
    goal.

    **Stages:** (1) ``object_grasped``: both fingers touch the block (any geom of each finger
    link in contact with it, penetration distance <= 0); (2) ``object_lifted``: the block's
    centre more than 0.03 m above its resting height on the table; (3) ``success``.

    Example:
        >>> import gymnasium as gym, stagegym
        >>> env = gym.make(  # doctest: +SKIP
        ...     "StageGym/FetchPickAndPlace-v0", obs_mode="state", cameras=()
        ... )
        >>> obs, info = env.reset(seed=0)  # doctest: +SKIP
        >>> obs["proprio"].shape, obs["goal"].shape, info["stage"]  # doctest: +SKIP
        ((10,), (3,), 0)
    """

    task = TASKS["StageGym/FetchPickAndPlace-v0"]
    has_goal = True
    camera_map: ClassVar[dict[str, str]] = {
        "front": "external_camera_0",
        "head": "head_camera_rgb",
        "gripper": "gripper_camera_rgb",
    }
    available_cameras: ClassVar[tuple[str, ...]] = tuple(camera_map)

    def _sim_build(self) -> None:
        module = _import_quietly("gymnasium_robotics.envs.fetch.pick_and_place")
        env = module.MujocoFetchPickAndPlaceEnv(reward_type="dense")
        self._env = env
        self._model, self._data = env.model, env.data
        self._fingers = [_subtree_geoms(self._model, name) for name in _FETCH_FINGERS]
        self._object = _subtree_geoms(self._model, "object0")
        self._obs = np.zeros(25)
        self._reward = 0.0

    def _sim_reset(self, seed: int, options: dict[str, Any]) -> None:
        obs, _ = self._env.reset(seed=seed)
        self._env._render_callback()  # moves the goal marker (Fetch does it only when rendering)
        self._obs = np.asarray(obs["observation"], np.float64)
        self._reward = float(self._env.compute_reward(self._obs[3:6], self._env.goal, {}))

    def _sim_step(self, action: np.ndarray) -> None:
        env = self._env
        env.step(action.astype(np.float64))
        # After mj_step, MuJoCo's positions (xpos, site_xpos, contacts) are those of the last
        # substep's start, and Fetch reads them: for its observation and to re-centre the
        # mocap at the next step. A restored state cannot reproduce such stale values, so
        # they are brought up to the final state here (the integration state, warm start
        # included, is untouched): the same physics, observations one substep fresher.
        _mujoco.set_physics_state(self._model, self._data, _mujoco.get_physics_state(
            self._model, self._data))  # fmt: skip
        self._obs = np.asarray(env._get_obs()["observation"], np.float64)
        self._reward = float(env.compute_reward(self._obs[3:6], env.goal, {}))

    @property
    def object_position(self) -> np.ndarray:
        """The block's centre (privileged; experts and tests)."""
        return self._obs[3:6].copy()

    @property
    def goal(self) -> np.ndarray:
        return np.asarray(self._env.goal, np.float64).copy()

    def is_grasped(self) -> bool:
        return _both_touch(self._data, self._object, self._fingers)

    def _sim_evaluate(self) -> Mapping[str, bool]:
        env = self._env
        return {
            "object_grasped": self.is_grasped(),
            "object_lifted": bool(self._obs[5] > env.height_offset + LIFT_HEIGHT),
            "success": bool(env._is_success(self._obs[3:6], env.goal)),
        }

    def _sim_dense_reward(self) -> float:
        return self._reward

    def _sim_proprio(self) -> np.ndarray:
        o = self._obs
        return np.concatenate([o[0:3], o[20:23], o[9:11], o[23:25]])

    def _sim_proprio_dim(self) -> int:
        return 10

    def _sim_goal(self) -> np.ndarray:
        return self._env.goal

    def _sim_goal_dim(self) -> int:
        return 3

    def _sim_privileged_state(self) -> np.ndarray:
        return np.concatenate([self._obs, self._env.goal])

    def _sim_state_dim(self) -> int:
        return 28

    def _sim_get_state(self) -> np.ndarray:
        return np.concatenate(
            [_mujoco.get_physics_state(self._model, self._data), np.asarray(self._env.goal)]
        )

    def _sim_set_state(self, state: np.ndarray) -> None:
        size = _mujoco.physics_state_size(self._model)
        if state.shape != (size + 3,):
            raise ValueError(
                f"{self.task.id}: sim state has shape {state.shape}, expected ({size + 3},)"
            )
        env = self._env
        env.goal = state[size:].copy()
        env._render_callback()  # the goal marker; its mj_forward is undone just below
        _mujoco.set_physics_state(self._model, self._data, state[:size])
        self._obs = np.asarray(env._get_obs()["observation"], np.float64)
        self._reward = float(env.compute_reward(self._obs[3:6], env.goal, {}))


# ----------------------------------------------------------------------------- Kitchen
#: the four subtasks, in stage order (gymnasium-robotics task names)
KITCHEN_TASKS = ("microwave", "kettle", "light switch", "slide cabinet")
_KITCHEN_FINGERS = ("panda0_leftfinger", "panda0_rightfinger")
#: our front view: the microwave, kettle, light switch and slide cabinet all in sight
_KITCHEN_FRONT = {
    "lookat": (-0.3, 0.5, 2.0),
    "distance": 2.4,
    "azimuth": 90.0,
    "elevation": -30.0,
}
#: FrankaKitchen's agent steps per episode (action repeat 1): see the class docstring
KITCHEN_HORIZON = TASKS["StageGym/FrankaKitchen-v0"].horizon


class FrankaKitchen(RoboticsTask):
    """Gymnasium-Robotics ``FrankaKitchen-v1``: microwave, kettle, light switch, slide cabinet.

    A Franka Panda in a kitchen, joint velocity control: action (9) = target velocities of
    the 7 arm joints and the 2 fingers in [-1, 1], times 2 rad/s (FrankaKitchen's own
    scaling), integrated from the (noisy) observed joint positions into position targets for
    the position actuators. One agent step is one FrankaKitchen step (40 MuJoCo substeps,
    0.08 s; action repeat 1). ``proprio`` (18) = FrankaKitchen's robot observation: the 9
    joint positions and 9 velocities with its observation noise. ``state`` (59) = its whole
    observation (robot + every kitchen joint's position and velocity, with its noise). Camera
    ``front``: a free camera in front of the kitchen (no model camera sees all four
    subtasks). No ``goal`` key: the goal is always the same four subtasks.
    ``reward_mode="dense"``: FrankaKitchen has no shaped reward; its own reward, the number of
    the four subtasks within its threshold, is returned.

    **Horizon:** four subtasks at 0.08 s a step do not fit in 100 steps (the expert needs
    ~250-265), so this task breaks the 100-step convention: the horizon is
    ``KITCHEN_HORIZON`` = 280 agent steps, FrankaKitchen's own ``max_episode_steps``, with
    action repeat 1 (a repeat of 2 would halve the control rate of a velocity-controlled arm
    and still need over 100 steps for the expert alone). Budgets counted in agent steps buy
    ~2.8x fewer episodes on this task than on the others.

    **Task Description:** open the microwave door, move the kettle from the bottom-left to
    the top-left burner, flip the light switch and slide the slide cabinet's door open, in
    that order.

    **Randomizations:** none in the initial state (FrankaKitchen starts every episode from
    the same configuration). The episode seed drives FrankaKitchen's uniform observation
    noise (``robot_noise_ratio`` 0.01 on robot joints, ``object_noise_ratio`` 0.0005 on the
    kitchen's), which also enters the dynamics: the velocity command is integrated from the
    noisy joint positions.

    **Success Conditions:** all four subtasks complete at once.

    **Stages:** FrankaKitchen's own completion test for each subtask: the subtask's joints
    (``achieved_goal``) within 0.3 (Euclidean, ``BONUS_THRESH``) of its goal
    configuration: microwave hinge -0.75 rad; kettle pose (-0.23, 0.75, 1.62) with quaternion
    (0.99, 0, 0, -0.06); light switch joints (-0.69, -0.05); slide cabinet 0.37 m. Stage *k*
    holds when the first *k* subtasks are all complete: (1) ``microwave_open``; (2)
    ``kettle_moved`` (and the microwave still open); (3) ``light_switch_on`` (and the two
    before); (4) ``success``: all four, the slide cabinet included. The test is on the
    current state (a door pushed shut again no longer counts), not FrankaKitchen's
    once-completed-always-completed episode list.

    Example:
        >>> import gymnasium as gym, stagegym
        >>> env = gym.make(  # doctest: +SKIP
        ...     "StageGym/FrankaKitchen-v0", obs_mode="state", cameras=()
        ... )
        >>> obs, info = env.reset(seed=0)  # doctest: +SKIP
        >>> obs["proprio"].shape, obs["state"].shape, info["stage"]  # doctest: +SKIP
        ((18,), (59,), 0)
    """

    task = TASKS["StageGym/FrankaKitchen-v0"]
    camera_map: ClassVar[dict[str, str]] = {"front": "front"}
    free_cameras: ClassVar[dict[str, dict[str, Any]]] = {"front": _KITCHEN_FRONT}
    available_cameras: ClassVar[tuple[str, ...]] = tuple(camera_map)
    cull = False  # the front view sees nearly the whole model

    def _sim_build(self) -> None:
        module = _import_quietly("gymnasium_robotics.envs.franka_kitchen.kitchen_env")
        self._goals = module.OBS_ELEMENT_GOALS
        self._indices = module.OBS_ELEMENT_INDICES
        env = module.KitchenEnv(
            tasks_to_complete=list(KITCHEN_TASKS),
            terminate_on_tasks_completed=False,
            remove_task_when_completed=False,
        )
        self._env = env
        self._robot = env.robot_env
        self._model, self._data = env.model, env.data
        self._obs = np.zeros(59)
        self._complete: set[str] = set()
        self._reward = 0.0

    def _completed(self) -> set[str]:
        # FrankaKitchen's own test (compute_reward fills step_task_completions)
        env = self._env
        achieved = {t: self._data.qpos[self._indices[t]] for t in KITCHEN_TASKS}
        self._reward = float(env.compute_reward(achieved, env.goal, {}))
        return set(env.step_task_completions)

    def _sim_reset(self, seed: int, options: dict[str, Any]) -> None:
        obs, _ = self._env.reset(seed=seed)
        self._obs = np.asarray(obs["observation"], np.float64)
        self._complete = self._completed()

    def _sim_step(self, action: np.ndarray) -> None:
        obs, _, _, _, _ = self._env.step(action.astype(np.float64))
        self._obs = np.asarray(obs["observation"], np.float64)
        self._complete = self._completed()

    @property
    def completed_subtasks(self) -> list[str]:
        """The subtasks complete in the current state, in stage order."""
        return [t for t in KITCHEN_TASKS if t in self._complete]

    def _sim_evaluate(self) -> Mapping[str, bool]:
        done = [t in self._complete for t in KITCHEN_TASKS]
        prefix = np.cumprod(done).astype(bool)
        return dict(zip(self.stage_names, prefix.tolist(), strict=True))

    def _sim_dense_reward(self) -> float:
        return self._reward

    def _sim_proprio(self) -> np.ndarray:
        return self._obs[:18]

    def _sim_proprio_dim(self) -> int:
        return 18

    def _sim_privileged_state(self) -> np.ndarray:
        return self._obs

    def _sim_state_dim(self) -> int:
        return 59

    def _sim_get_state(self) -> np.ndarray:
        # Besides MuJoCo's state: the last (noisy) observation, from which the next velocity
        # command is integrated, and the noise generator's state.
        return np.concatenate(
            [
                _mujoco.get_physics_state(self._model, self._data),
                self._obs,
                _rng_state(self._robot.np_random),
            ]
        )

    def _sim_set_state(self, state: np.ndarray) -> None:
        size = _mujoco.physics_state_size(self._model)
        expected = size + 59 + _RNG_SIZE
        if state.shape != (expected,):
            raise ValueError(
                f"{self.task.id}: sim state has shape {state.shape}, expected ({expected},)"
            )
        _mujoco.set_physics_state(self._model, self._data, state[:size])
        self._obs = state[size : size + 59].copy()
        self._robot._last_robot_qpos = self._obs[:9].copy()
        _set_rng_state(self._robot.np_random, state[size + 59 :])
        self._complete = self._completed()
