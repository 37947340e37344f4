"""Meta-World v3 tasks: five Sawyer manipulation tasks with a front camera at 224 px.

The adapter builds Meta-World's own task class (``metaworld.env_dict.ALL_V3_ENVIRONMENTS``)
directly rather than through ``gym.make("Meta-World/MT1", ...)``: MT1 draws each episode's
object and goal positions from a fixed pool of 50 variations picked by its wrapper's own
RNG, and wraps the env in a 500-step ``TimeLimit`` plus bookkeeping wrappers. Built directly,
the variation is drawn from the episode seed at every reset (unbounded and reproducible),
there is no foreign time limit under our 100-step horizon, and the step is one call deep.
The physics, reward and success code are Meta-World's own, untouched.

Common to all five tasks: action ``(dx, dy, dz, grip)`` in [-1, 1] (Meta-World's mocap
position control, 1 cm per unit per simulator step), action repeat 2 (one agent step = two
Meta-World steps), 100 agent steps. ``proprio`` = hand position (3) + gripper opening (1),
the first four values of Meta-World's observation. ``state`` (obs modes ``"state"`` and
``"rgb+state"``) = Meta-World's full 39-dim observation with the goal filled in (current
hand/gripper/object poses, the previous frame's, the goal position). The camera ``front`` is
Meta-World's ``corner4`` (the view TD-MPC2, MoDem and DEMO3 use), mounted upside down in the
model and rotated 180 degrees here. Every goal is drawn as a marker in that view, so there is no
``goal`` key. ``reward_mode="dense"`` returns Meta-World's v2 shaped reward (0 to 10) of the
last simulator step. ``stage_progress()``: minus the hand-object distance before the grasp,
minus Meta-World's ``obj_to_target`` after it (undefined on assembly, whose info does not
compute it).

The grasp flag is our own: Meta-World's ``grasp_success`` is a per-task heuristic that
misses real grasps (on peg-insert-side it stays False through 12 of 50 successful expert
episodes). A task's object counts as grasped when **both** fingers (any geom of the
``leftclaw`` subtree and any geom of the ``rightclaw`` subtree, pads included) are in contact
with the object (any geom of its body subtree) with penetration distance <= 0.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from stagegym.envs import _mujoco
from stagegym.specs import TASKS

__all__ = [
    "MetaWorldAssembly",
    "MetaWorldPegInsertSide",
    "MetaWorldPickPlace",
    "MetaWorldStickPull",
    "MetaWorldStickPush",
    "MetaWorldTask",
]

#: Meta-World camera behind each StageGym camera name
_CAMERAS = {"front": "corner4"}
#: cameras whose model frame is upside down (their upright view is a 180-degree rotation)
_ROTATED = ("corner", "corner2", "corner3", "corner4")
#: per-episode attributes of Meta-World's env that its success and reward code read; saved
#: with the physics state so that a restored state evaluates exactly as the original
_EPISODE_VECTORS = (
    "_target_pos",
    "obj_init_pos",
    "stick_init_pos",
    "peg_head_pos_init",
    "init_tcp",
    "init_left_pad",
    "init_right_pad",
)
_FINGER_BODIES = ("leftclaw", "rightclaw")
#: Meta-World refuses to step past ``max_path_length`` (500); our horizon is 200 of its steps,
#: but a user calling set_sim_state/step freely must never hit that wall.
_NO_LIMIT = 2**62


class MetaWorldTask(_mujoco.MujocoStageEnv):
    """Base of the Meta-World tasks (see the module docstring).

    Extra keyword: ``render_quality`` -- ``"fast"`` (default: MSAA, shadows and reflections off) or
    ``"default"`` (Meta-World's own settings: 4x MSAA, 4096 px shadow map, reflections).
    """

    available_cameras: ClassVar[tuple[str, ...]] = tuple(_CAMERAS)
    #: body whose geoms make up the object to grasp
    grasp_body: ClassVar[str]
    #: whether Meta-World's info carries the object-target distance its success thresholds
    reports_obj_to_target: ClassVar[bool] = True

    @property
    def sim_observation(self) -> np.ndarray:
        """Meta-World's current 39-dim observation (goal included); what its scripted
        policies read. A copy."""
        return self._obs.copy()

    # ----------------------------------------------------------------- build / reset / step
    def _sim_build(self) -> None:
        from metaworld.env_dict import ALL_V3_ENVIRONMENTS

        env = ALL_V3_ENVIRONMENTS[self.task.backend_id]()
        # What Meta-World's own goal-observable variants do, minus their fixed seed: task
        # variation from env.np_random at every reset, the goal in the 39-dim observation.
        env._freeze_rand_vec = False
        env.seeded_rand_vec = True
        env._set_task_called = True
        env._partially_observable = False
        del env.sawyer_observation_space  # cached with the goal hidden; recompute
        env.max_path_length = _NO_LIMIT
        self._env = env
        self._model, self._data = env.model, env.data
        self._fingers = [self._subtree_geoms(name) for name in _FINGER_BODIES]
        self._object_geoms = self._subtree_geoms(self.grasp_body)
        self._obs = np.zeros(39)
        self._mw_info: dict[str, Any] = {}
        self._mw_reward = 0.0

    def _subtree_geoms(self, body_name: str) -> frozenset[int]:
        model = self._model
        root = model.body(body_name).id
        bodies = {root}
        for b in range(model.nbody):  # parents precede children in MuJoCo's body order
            if model.body_parentid[b] in bodies and b != 0:
                bodies.add(b)
        return frozenset(g for g in range(model.ngeom) if model.geom_bodyid[g] in bodies)

    def _sim_reset(self, seed: int, options: dict[str, Any]) -> None:
        env = self._env
        env.seed(seed)
        obs, _ = env.reset()
        self._obs = np.asarray(obs, dtype=np.float64)
        self._mw_reward, self._mw_info = env.evaluate_state(self._obs, np.zeros(4))

    def _sim_step(self, action: np.ndarray) -> None:
        obs, reward, _, _, info = self._env.step(action)
        self._obs = np.asarray(obs, dtype=np.float64)
        self._mw_reward, self._mw_info = float(reward), info

    # ----------------------------------------------------------------- stages and reward
    def is_grasped(self) -> bool:
        """Both fingers touch the task's object (the grasp flag; see the module docstring)."""
        contact = self._data.contact
        n = self._data.ncon
        if n == 0:
            return False
        g1, g2, dist = contact.geom1[:n], contact.geom2[:n], contact.dist[:n]
        touching = [False, False]
        for a, b, d in zip(g1, g2, dist, strict=True):
            if d > 0.0:
                continue
            if a in self._object_geoms:
                other = b
            elif b in self._object_geoms:
                other = a
            else:
                continue
            for i, finger in enumerate(self._fingers):
                touching[i] |= other in finger
        return touching[0] and touching[1]

    def _sim_evaluate(self) -> Mapping[str, bool]:
        return {
            self.stage_names[0]: self.is_grasped(),
            "success": bool(self._mw_info.get("success", False)),
        }

    def _sim_dense_reward(self) -> float:
        return float(self._mw_reward)

    def _sim_stage_progress(self, stage: int) -> float | None:
        if stage == 0:  # the grasp: hand to object
            return -float(np.linalg.norm(self._obs[0:3] - self._obs[4:7]))
        if not self.reports_obj_to_target:
            return None
        return -float(self._mw_info["obj_to_target"])  # what Meta-World's success thresholds

    # ----------------------------------------------------------------- observations
    def _sim_proprio(self) -> np.ndarray:
        return self._obs[:4]

    def _sim_proprio_dim(self) -> int:
        return 4

    def _sim_privileged_state(self) -> np.ndarray:
        return self._obs

    def _sim_state_dim(self) -> int:
        return 39

    def _camera_renderer(self) -> _mujoco.CameraRenderer:
        # Made at the first frame, not at construction: AsyncVectorEnv builds a throwaway env
        # in the parent process before forking its workers, and an EGL display initialised
        # before a fork deadlocks the children's rendering.
        if self._renderer is None:
            self._renderer = _mujoco.CameraRenderer(
                self._model,
                self._data,
                self.image_size,
                self.image_size,
                quality=self.render_quality,
                rotate=_ROTATED,
                # corner4 sees the whole scene (view culling found nothing to leave out on
                # any of the five tasks), so the check would only cost time
                cull=False,
                owner=self.task.id,
            )
        return self._renderer

    def _sim_render_cameras(self) -> Mapping[str, np.ndarray]:
        renderer = self._camera_renderer()
        return {cam: renderer.render(_CAMERAS[cam]) for cam in self.cameras}

    def _sim_render_front(self) -> np.ndarray:
        return self._camera_renderer().render(_CAMERAS["front"])

    # ----------------------------------------------------------------- exact state
    def _sim_get_state(self) -> np.ndarray:
        env, model = self._env, self._model
        episode = [
            np.asarray(getattr(env, name, np.zeros(3)), np.float64).ravel()[:3]
            for name in _EPISODE_VECTORS
        ]
        return np.concatenate(
            [
                _mujoco.get_physics_state(model, self._data),
                model.body_pos.ravel(),  # reset_model moves bodies (box, peg) in the model
                model.site_pos.ravel(),
                self._obs[18:36],  # previous frame of the stacked observation
                *episode,
            ]
        )

    def _sim_set_state(self, state: np.ndarray) -> None:
        env, model = self._env, self._model
        sizes = [
            _mujoco.physics_state_size(model),
            model.body_pos.size,
            model.site_pos.size,
            18,
            *(3 for _ in _EPISODE_VECTORS),
        ]
        if state.shape != (sum(sizes),):
            raise ValueError(
                f"{self.task.id}: sim state has shape {state.shape}, expected ({sum(sizes)},)"
            )
        parts = np.split(state, np.cumsum(sizes)[:-1])
        model.body_pos[:] = parts[1].reshape(model.body_pos.shape)
        model.site_pos[:] = parts[2].reshape(model.site_pos.shape)
        _mujoco.set_physics_state(model, self._data, parts[0])
        for name, value in zip(_EPISODE_VECTORS, parts[4:], strict=True):
            if getattr(env, name, None) is not None:
                setattr(env, name, value.copy())
        current = env._get_curr_obs_combined_no_goal()
        self._obs = np.hstack((current, parts[3], env._get_pos_goal()))
        env._prev_obs = current
        self._mw_reward, self._mw_info = env.evaluate_state(self._obs, np.zeros(4))


class MetaWorldAssembly(MetaWorldTask):
    """Meta-World ``assembly-v3``: put the round nut's ring over the peg.

    **Task Description:** grasp the nut (a ring with a handle, the "wrench") by its handle,
    carry it to the peg and lower the ring over the peg.

    **Randomizations:** the peg's x, y are uniform in [-0.1, 0.1] x [0.75, 0.85] (its top at
    z = 0.1); the nut starts at (0, 0.6, 0.02) (Meta-World's range for it is a single point).

    **Success Conditions:** Meta-World's ``success``: the nut centre is within 0.02 m of the
    peg top in x-y and below it (``radius < 0.02 and target_z - nut_z > 0``).

    **Stages:** (1) ``hook_grasped``: both fingers touch the nut body (handle or ring), contact
    distance <= 0; (2) ``success``.

    Example:
        >>> import gymnasium as gym, stagegym
        >>> env = gym.make("StageGym/MetaWorldAssembly-v0", obs_mode="state", cameras=())
        >>> obs, info = env.reset(seed=0)
        >>> obs["proprio"].shape, obs["state"].shape, info["stage"], info["stage_flags"]
        ((4,), (39,), 0, {'hook_grasped': False, 'success': False})
    """

    task = TASKS["StageGym/MetaWorldAssembly-v0"]
    grasp_body = "RoundNut"
    reports_obj_to_target = False  # assembly-v3's info holds 0.0 there at every step


class MetaWorldPegInsertSide(MetaWorldTask):
    """Meta-World ``peg-insert-side-v3``: insert a peg sideways into a hole in a box.

    **Task Description:** pick up the peg lying on the table and push its head into the hole
    in the side of the box.

    **Randomizations:** peg x, y uniform in [0, 0.2] x [0.5, 0.7]; box x, y uniform in
    [-0.35, -0.25] x [0.4, 0.7]; redrawn until the two are at least 0.1 m apart in x-y. The
    goal is the hole, 0.03 m in x and 0.13 m up from the box origin.

    **Success Conditions:** Meta-World's ``success``: the scaled distance from the peg head to
    the goal, ``|(head - goal) * (1, 2, 2)|``, is at most 0.07.

    **Stages:** (1) ``peg_grasped``: both fingers touch the peg, contact distance <= 0
    (Meta-World's ``grasp_success`` misses many real grasps here); (2) ``success``.

    Example:
        >>> import gymnasium as gym, stagegym
        >>> env = gym.make("StageGym/MetaWorldPegInsertSide-v0")
        >>> obs, info = env.reset(seed=0)
        >>> obs["rgb_front"].shape, obs["proprio"].shape
        ((224, 224, 3), (4,))
    """

    task = TASKS["StageGym/MetaWorldPegInsertSide-v0"]
    grasp_body = "peg"


class MetaWorldStickPush(MetaWorldTask):
    """Meta-World ``stick-push-v3``: push a thermos to the goal with a stick.

    **Task Description:** grasp the stick and use it to push the thermos (the "object") along
    the table to the goal marker.

    **Randomizations:** stick x, y uniform in [-0.08, -0.03] x [0.58, 0.62]; goal x, y uniform
    in [0.399, 0.401] x [0.55, 0.6]; redrawn until at least 0.1 m apart in x-y. The thermos
    starts at the same place every episode.

    **Success Conditions:** Meta-World's ``success``: the thermos's insertion point is within
    0.12 m of the goal **and** Meta-World's own grasp test holds (both pads push on the stick
    with positive contact force, the gripper is closing, and the stick is more than 0.01 m
    above its start height). So success drops when the stick is let go.

    **Stages:** (1) ``stick_grasped``: both fingers touch the stick, contact distance <= 0;
    (2) ``success``.
    """

    task = TASKS["StageGym/MetaWorldStickPush-v0"]
    grasp_body = "stick"


class MetaWorldStickPull(MetaWorldTask):
    """Meta-World ``stick-pull-v3``: hook a thermos's handle with a stick and pull it to goal.

    **Task Description:** grasp the stick, insert its end into the thermos's handle and pull
    the thermos to the goal marker.

    **Randomizations:** stick x, y uniform in [-0.1, 0] x [0.55, 0.65]; goal x, y uniform in
    [0.35, 0.45] x [0.45, 0.55]; redrawn until at least 0.1 m apart in x-y.

    **Success Conditions:** Meta-World's ``success``: the handle is within 0.12 m of the goal
    and the stick's end is inside the handle (Meta-World's ``_stick_is_inserted``).

    **Stages:** (1) ``stick_grasped``: both fingers touch the stick, contact distance <= 0;
    (2) ``success``.
    """

    task = TASKS["StageGym/MetaWorldStickPull-v0"]
    grasp_body = "stick"


class MetaWorldPickPlace(MetaWorldTask):
    """Meta-World ``pick-place-v3``: pick up a puck and hold it at a goal in the air.

    **Task Description:** grasp the small cylinder (the "cube"), lift it and bring it to the
    goal marker (blue) above the table.

    **Randomizations:** object x, y uniform in [-0.1, 0.1] x [0.6, 0.7]; goal uniform in
    [-0.1, 0.1] x [0.8, 0.9] x [0.05, 0.3]; redrawn until at least 0.15 m apart in x-y.

    **Success Conditions:** Meta-World's ``success``: the object is within 0.07 m of the goal.
    (Meta-World has no "static" test; the object must be held there, and success drops when
    it is released and falls.)

    **Stages:** (1) ``cube_grasped``: both fingers touch the object, contact distance <= 0;
    (2) ``success``.
    """

    task = TASKS["StageGym/MetaWorldPickPlace-v0"]
    grasp_body = "obj"
