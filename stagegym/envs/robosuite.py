"""robosuite 1.5 tasks: Lift, Door, PickPlaceCan and Stack with a Panda arm under OSC_POSE.

Common to all four tasks: robosuite's own environment classes (``robosuite.make``), a Panda
with its default composite controller (arm ``OSC_POSE``, delta end-effector position and
axis-angle rotation, 0.05 m / 0.5 rad per unit action; gripper open/close), control at
20 Hz, action repeat 1, 100 agent steps. Cameras: ``agentview`` (front, over the table) and
``eye_in_hand`` (``robot0_eye_in_hand``, on the wrist), 128 px, upright (robosuite's default
``"opengl"`` image convention is upside down; we render ourselves and flip). ``proprio`` =
end-effector position (3) + quaternion (4, xyzw) + gripper finger positions (2).
``state`` = robosuite's ``robot0_proprio-state`` + ``object-state``. N = 1: the only stage is
robosuite's ``_check_success()``. ``reward_mode="dense"`` returns robosuite's shaped reward
(``reward_shaping=True``). Goals are fixed in the scene and visible, so there is no ``goal``.

Why not robosuite's ``GymWrapper``: it fails ``check_env`` (no ``metadata``, no
``_np_random``) and reports the horizon as ``terminated``. Here robosuite's own ``done`` is
switched off (``ignore_done=True``) and the shared base class truncates at 100 steps.

Rendering: robosuite's ``hard_reset=True`` rebuilds the model and its render context at every
reset. We use ``hard_reset=False`` (the placement samplers still redraw every object pose at
each reset) and render the cameras with our own :class:`~stagegym.envs._mujoco.CameraRenderer`
on robosuite's model, so the fast settings hold for the whole life of the env (and geoms
out of a camera's view, most of the arm for the wrist camera, are left out of its frames).
Our step skips robosuite's per-substep sampling of its observables and recomputes them
from the final state (the same values; see ``_install_lean_step``). Seeding: the
episode seed resets robosuite's generator (``env.rng``, shared by its placement samplers and
the robot's joint-noise draw) in place at every reset.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from stagegym.envs import _mujoco
from stagegym.specs import TASKS

__all__ = [
    "RobosuiteDoor",
    "RobosuiteLift",
    "RobosuitePickPlaceCan",
    "RobosuiteStack",
    "RobosuiteTask",
]

#: robosuite camera behind each StageGym camera name
_CAMERAS = {
    "agentview": "agentview",
    "eye_in_hand": "robot0_eye_in_hand",
    "frontview": "frontview",
    "birdview": "birdview",
    "sideview": "sideview",
}
_PROPRIO_KEYS = ("robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos")
#: robosuite's "done" is off; this only keeps its internal timestep counter meaningful
_NO_LIMIT = 2**62


def robosuite_kwargs(env_name: str) -> dict[str, Any]:
    """The ``robosuite.make`` keywords behind our tasks, without the camera/renderer ones.

    Example:
        >>> robosuite_kwargs("Lift")["robots"]
        'Panda'
    """
    return {
        "env_name": env_name,
        "robots": "Panda",
        "reward_shaping": True,
        "control_freq": 20,
        "horizon": _NO_LIMIT,
        "ignore_done": True,
        "use_object_obs": True,
    }


class RobosuiteTask(_mujoco.MujocoStageEnv):
    """Base of the robosuite tasks (see the module docstring).

    Extra keyword: ``render_quality`` -- ``"fast"`` (default: MSAA, shadows and reflections off) or
    ``"default"`` (the model's own settings).
    """

    available_cameras: ClassVar[tuple[str, ...]] = tuple(_CAMERAS)

    # ----------------------------------------------------------------- build / reset / step
    def _sim_build(self) -> None:
        # robosuite logs a warning about its private macro file at import; not actionable.
        logging.getLogger("robosuite_logs").setLevel(logging.ERROR)
        import robosuite
        from robosuite.controllers import load_composite_controller_config

        self._env = robosuite.make(
            **robosuite_kwargs(self.task.backend_id),
            controller_configs=load_composite_controller_config(robot="Panda"),
            has_renderer=False,
            has_offscreen_renderer=False,
            use_camera_obs=False,
            hard_reset=False,
            seed=0,  # robosuite resets once while it builds: make that reset the same everywhere
        )
        self._in_step = [False]
        _install_lean_step(self._env, self._in_step)
        self._raw_obs: dict[str, np.ndarray] = self._env.reset()
        self._reward = 0.0

    def _sim_reset(self, seed: int, options: dict[str, Any]) -> None:
        # The placement samplers hold a reference to env.rng; reseed it in place.
        self._env.rng.bit_generator.state = np.random.default_rng(seed).bit_generator.state
        self._env.reset()
        self._raw_obs = self._observations()
        self._reward = 0.0

    def _observations(self) -> dict[str, np.ndarray]:
        # Recomputed from the current simulator state: robosuite's step returns each
        # sensor's last sample, taken on a sub-step clock of its own that a restored state
        # cannot reproduce. Two passes: robosuite's sensors share a cache, and some read an
        # entry that the same pass only computes later (PickPlace's can-to-gripper pose
        # reads the can pose), so the first pass brings the whole cache up to this state.
        self._env._update_observables(force=True)
        return self._env._get_observations(force_update=True)

    def _sim_step(self, action: np.ndarray) -> None:
        self._in_step[0] = True
        try:
            _, reward, _, _ = self._env.step(action.astype(np.float64))
        finally:
            self._in_step[0] = False
        self._raw_obs = self._observations()
        self._reward = float(reward)

    # ----------------------------------------------------------------- stages and reward
    def _sim_evaluate(self) -> Mapping[str, bool]:
        return {"success": bool(self._env._check_success())}

    def _sim_dense_reward(self) -> float:
        return self._reward

    # ----------------------------------------------------------------- observations
    def _sim_proprio(self) -> np.ndarray:
        return np.concatenate([self._raw_obs[k] for k in _PROPRIO_KEYS])

    def _sim_proprio_dim(self) -> int:
        return int(sum(np.size(self._raw_obs[k]) for k in _PROPRIO_KEYS))

    def _sim_privileged_state(self) -> np.ndarray:
        raw = self._raw_obs
        return np.concatenate([raw["robot0_proprio-state"], raw["object-state"]])

    def _sim_state_dim(self) -> int:
        return int(self._sim_privileged_state().size)

    def _camera_renderer(self) -> _mujoco.CameraRenderer:
        # Made at the first frame, not at construction: AsyncVectorEnv builds a throwaway env
        # in the parent process before forking its workers, and an EGL display initialised
        # before a fork deadlocks the children's rendering.
        if self._renderer is None:
            sim = self._env.sim
            renderer = _mujoco.CameraRenderer(
                sim.model._model,
                sim.data._data,
                self.image_size,
                self.image_size,
                quality=self.render_quality,
                owner=self.task.id,
            )
            # robosuite's renderer shows visual meshes (group 1) and hides collision geoms
            # (group 0); so must we, or the collision hulls are drawn over the scene.
            renderer.option.geomgroup[0] = 0
            renderer.option.geomgroup[1] = 1
            self._renderer = renderer
        return self._renderer

    def _sim_render_cameras(self) -> Mapping[str, np.ndarray]:
        renderer = self._camera_renderer()
        return {cam: renderer.render(_CAMERAS[cam]) for cam in self.cameras}

    def _sim_render_front(self) -> np.ndarray:
        return self._camera_renderer().render(_CAMERAS["agentview"])

    # ----------------------------------------------------------------- exact state
    def _sim_get_state(self) -> np.ndarray:
        sim = self._env.sim
        model = sim.model._model
        return np.concatenate(
            [
                _mujoco.get_physics_state(model, sim.data._data),
                model.body_pos.ravel(),  # fixtures (the door frame) are placed in the model
                model.body_quat.ravel(),
                *(_gripper_command(g) for g in self._grippers()),
                *(_controller_state(c) for c in self._controllers()),
            ]
        )

    def _controllers(self) -> list[Any]:
        # OSC pulls the arm's null space towards the joint angles (and pose) it was reset at,
        # which carry the episode's joint noise: controller state outside MuJoCo as well.
        return [
            part
            for robot in self._env.robots
            for part in robot.composite_controller.part_controllers.values()
            if all(getattr(part, f, None) is not None for f in _CONTROLLER_FIELDS)
        ]

    def _grippers(self) -> list[Any]:
        # robosuite's grippers integrate open/close commands at a limited speed in
        # ``current_action``: controller state outside MuJoCo that a replay must restore.
        return [robot.gripper[arm] for robot in self._env.robots for arm in robot.arms]

    def _sim_set_state(self, state: np.ndarray) -> None:
        sim = self._env.sim
        model = sim.model._model
        grippers, controllers = self._grippers(), self._controllers()
        sizes = [
            _mujoco.physics_state_size(model),
            model.body_pos.size,
            model.body_quat.size,
            *(len(g.actuators) for g in grippers),
            *(_controller_state(c).size for c in controllers),
        ]
        if state.shape != (sum(sizes),):
            raise ValueError(
                f"{self.task.id}: sim state has shape {state.shape}, expected ({sum(sizes)},)"
            )
        physics, body_pos, body_quat, *rest = np.split(state, np.cumsum(sizes)[:-1])
        model.body_pos[:] = body_pos.reshape(model.body_pos.shape)
        model.body_quat[:] = body_quat.reshape(model.body_quat.shape)
        for gripper, value in zip(grippers, rest[: len(grippers)], strict=True):
            gripper.current_action = value.copy()
        for controller, value in zip(controllers, rest[len(grippers) :], strict=True):
            _set_controller_state(controller, value)
        _mujoco.set_physics_state(model, sim.data._data, physics)
        self._raw_obs = self._observations()


def _install_lean_step(env: Any, in_step: list[bool]) -> None:
    """Leave out of robosuite's step the work whose results we never read.

    robosuite's ``step`` runs 25 physics substeps per agent step and, after each, samples
    every observable (robot proprio, object states) into its observation buffers; at the end
    it assembles an observation dict. We ignore both: :meth:`RobosuiteTask._observations`
    recomputes the observables from the final state (``force_update=True``), which gives
    the same values. So while our step runs (``in_step[0]``) the unforced updates and the
    unforced dict are skipped; any other caller gets robosuite's own behaviour.
    Its ``_pre_action`` also recomputes the robot's action size (a concatenation of the
    controllers' limits) three times per substep to split the action among robots; with
    one robot the whole action is that robot's (its ``control`` still checks the size).
    None of this touches the physics: the same controller code sets the same torques.
    """
    if len(env.robots) != 1:
        raise ValueError(f"expected one robot, got {len(env.robots)}")
    update_observables, get_observations = env._update_observables, env._get_observations

    def lean_update_observables(force: bool = False) -> None:
        if force or not in_step[0]:
            update_observables(force=force)

    def lean_get_observations(force_update: bool = False) -> dict[str, Any]:
        if force_update or not in_step[0]:
            return get_observations(force_update=force_update)
        return {}

    def lean_pre_action(action: np.ndarray, policy_step: bool = False) -> None:
        env.robots[0].control(action, policy_step=policy_step)

    env._update_observables = lean_update_observables
    env._get_observations = lean_get_observations
    env._pre_action = lean_pre_action


_CONTROLLER_FIELDS = ("initial_joint", "initial_ref_pos", "initial_ref_ori_mat")


def _controller_state(controller: Any) -> np.ndarray:
    return np.concatenate(
        [np.asarray(getattr(controller, f), np.float64).ravel() for f in _CONTROLLER_FIELDS]
    )


def _set_controller_state(controller: Any, value: np.ndarray) -> None:
    start = 0
    for field in _CONTROLLER_FIELDS:
        shape = np.shape(getattr(controller, field))
        size = int(np.prod(shape))
        setattr(controller, field, value[start : start + size].reshape(shape).copy())
        start += size
    # its cached pose, Jacobian and mass matrix belong to the old state: refresh at next use
    controller.new_update = True


def _gripper_command(gripper: Any) -> np.ndarray:
    # One value per actuator; robosuite starts it as zeros(dof) and broadcasts it to one per
    # actuator at the first step, so give it its stepped shape from the start.
    return np.broadcast_to(gripper.current_action, (len(gripper.actuators),)).astype(np.float64)


class RobosuiteLift(RobosuiteTask):
    """robosuite ``Lift``: lift a cube off the table.

    **Task Description:** grasp the red cube on the table and lift it.

    **Randomizations:** cube x, y uniform in [-0.03, 0.03] m around the table centre, z
    rotation uniform in [0, 2 pi); Panda joint angles get Gaussian noise (std 0.02 rad).

    **Success Conditions:** robosuite's ``_check_success()``: the cube's centre is more than
    0.04 m above the table top.

    **Stages:** (1) ``success``.

    Example:
        >>> import gymnasium as gym, stagegym
        >>> env = gym.make(  # doctest: +SKIP
        ...     "StageGym/RobosuiteLift-v0", obs_mode="state", cameras=()
        ... )
        >>> obs, info = env.reset(seed=0)  # doctest: +SKIP
        >>> obs["proprio"].shape, info["stage_flags"]  # doctest: +SKIP
        ((9,), {'success': False})
    """

    task = TASKS["StageGym/RobosuiteLift-v0"]


class RobosuiteDoor(RobosuiteTask):
    """robosuite ``Door``: turn the handle and pull the door open.

    **Task Description:** the door is latched: turn its handle to unlatch it, then swing the
    door open about its hinge.

    **Randomizations:** door frame x offset uniform in [0.07, 0.09] m, y in [-0.01, 0.01] m,
    z rotation uniform in [-pi/2 - 0.25, -pi/2]; Panda joint noise (std 0.02 rad).

    **Success Conditions:** robosuite's ``_check_success()``: the hinge angle exceeds 0.3 rad.

    **Stages:** (1) ``success``.
    """

    task = TASKS["StageGym/RobosuiteDoor-v0"]


class RobosuitePickPlaceCan(RobosuiteTask):
    """robosuite ``PickPlaceCan``: move a can from one bin into its target bin.

    **Task Description:** pick the can from the left bin and place it in the can's quarter
    of the right bin.

    **Randomizations:** can x, y uniform over the start bin, z rotation uniform; Panda joint
    noise (std 0.02 rad).

    **Success Conditions:** robosuite's ``_check_success()``: the can's centre is inside the
    target quarter of the bin (x-y inside it, z within 0.1 m above the bin floor) **and** the
    gripper is away from it (``1 - tanh(10 d) < 0.6``, i.e. end-effector-to-can distance
    d > ~0.069 m). Success therefore needs the can released.

    **Stages:** (1) ``success``.
    """

    task = TASKS["StageGym/RobosuitePickPlaceCan-v0"]


class RobosuiteStack(RobosuiteTask):
    """robosuite ``Stack``: stack the red cube A on the green cube B.

    **Task Description:** grasp cube A, lift it over cube B, lower it onto B and let go.

    **Randomizations:** both cubes' x, y uniform in [-0.08, 0.08] m around the table centre
    (non-overlapping), z rotation uniform; Panda joint noise (std 0.02 rad).

    **Success Conditions:** robosuite's ``_check_success()`` (``staged_rewards()[2] > 0``):
    cube A is more than 0.04 m above the table top, A touches B, and the gripper does not
    grasp A.

    **Stages:** (1) ``success``.
    """

    task = TASKS["StageGym/RobosuiteStack-v0"]
