"""ManiSkill3 tasks: five Panda tabletop tasks and two Unitree G1 humanoid tasks.

Each task is a small :class:`ManiSkillTask` subclass that names its ManiSkill env, its robot,
the objects its stage flags look at and the flags themselves; the shared machinery (building
the ManiSkill env, rendering, proprioception, state, batching) lives in the base class.

How the ManiSkill env is driven (measured on SAPIEN 3.0 / lavapipe, see
``benchmarks/bench_maniskill.py``):

- The ManiSkill env is built with ``obs_mode="state"`` (our ``"state"`` and ``"rgb+state"``)
  or ``"none"``, never with an image mode: ManiSkill would render every camera on every control
  step, i.e. twice per agent step with action repeat 2. We render the requested cameras once,
  after the last control step, straight from the sensors (``shader_pack="minimal"``).
- With ``obs_mode="state"`` (no cameras) and no ``render_mode`` the env is built with
  ``render_backend="none"``: no camera sensor, no render scene, nothing renders (experts,
  demo generation). SAPIEN still opens
  its Vulkan device to load the robots' visual materials, so a driver is needed all the same.
- A rendering env first builds a headless twin to size its spaces and builds the renderer on
  the first ``reset()``. SAPIEN's renderer does not survive ``fork()`` (a forked child hangs in
  the driver), and ``gym.make_vec(..., vectorization_mode="async")`` makes one env in the parent
  before it forks its workers; with this laziness that parent env never touches the renderer.
  A fork child of a process that did render raises :class:`RendererForkError` instead of
  hanging.
- ManiSkill's own episode limits never apply: the env class is instantiated directly (no
  ``TimeLimit`` wrapper) and ManiSkill never auto-resets; StageGym's horizon rules.
- ``num_envs > 1`` runs ManiSkill's GPU simulation (CUDA only) with batched arrays; see
  :class:`ManiSkillTask`.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from stagegym.core import StageEnv, renderer_fork_message, stage_reward
from stagegym.errors import RendererForkError, VulkanUnavailableError
from stagegym.specs import TASKS

__all__ = [
    "HumanoidPlaceApple",
    "HumanoidTransportBox",
    "LiftPegUpright",
    "ManiSkillTask",
    "PegInsertion",
    "PickPlace",
    "PokeCube",
    "RendererForkError",
    "StackCube",
]

#: StageGym camera name -> ManiSkill sensor uid
CAMERA_UIDS: dict[str, str] = {"base": "base_camera", "hand": "hand_camera", "head": "head_camera"}
#: size of the ``render()`` front view (ManiSkill's own 512 px costs ~16x a 128 px camera)
FRONT_VIEW_SIZE = 256

# pid of the process that initialised SAPIEN's renderer (see the module docstring on fork)
_RENDER_PID: int | None = None

_VULKAN_HINTS = (
    "physical device",
    "vk::",
    "vulkan",
    "ErrorIncompatibleDriver",
    "ErrorInitializationFailed",
    "rendering device",
)


class _DropUnsupportedRobotWarning(logging.Filter):
    # PokeCube/PickCube/LiftPegUpright list only "panda", but "panda_wristcam" is the same arm
    # (same joints, controllers and collision model) with a camera link; the warning is noise.
    def filter(self, record: logging.LogRecord) -> bool:
        return "not in the task's list of supported robots" not in record.getMessage()


def _import_maniskill() -> Any:
    import mani_skill.envs  # registers the ManiSkill envs
    from mani_skill.utils.logging_utils import logger

    if not any(isinstance(f, _DropUnsupportedRobotWarning) for f in logger.filters):
        logger.addFilter(_DropUnsupportedRobotWarning())
    return mani_skill.envs


def _vulkan_error(exc: BaseException) -> VulkanUnavailableError:
    return VulkanUnavailableError(
        "SAPIEN (ManiSkill's renderer) found no usable Vulkan device "
        f"({type(exc).__name__}: {exc}). On a CPU-only machine SAPIEN 3 needs Mesa >= 25 "
        "lavapipe: Debian 12's own mesa-vulkan-drivers (22.3) is too old. Install it with "
        "`.ci/system-deps.sh` (adds bookworm-backports and installs mesa-vulkan-drivers and "
        "libvulkan1), or point VK_ICD_FILENAMES at a lavapipe ICD JSON. SAPIEN needs the "
        "device even for state-only envs (it loads the robots' visual materials)."
    )


def _to_numpy(x: Any) -> np.ndarray:
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    return np.asarray(x)


def _reset_env_mask(num_envs: int, options: Mapping[str, Any]) -> np.ndarray:
    """Which envs a ManiSkill ``reset(options=...)`` resets: ``options["env_idx"]`` or all."""
    mask = np.zeros(num_envs, dtype=bool)
    env_idx = options.get("env_idx")
    if env_idx is None:
        mask[:] = True
    else:
        mask[_to_numpy(env_idx).astype(np.int64).reshape(-1)] = True
    return mask


def _panda_is_grasping(agent: Any, obj: Any, max_angle: float = 85) -> Any:
    """``agent.is_grasping(obj, max_angle=...)`` (Panda), skipping it when it must be False.

    ManiSkill's test needs >= 0.5 N of contact force on *both* fingers; only then does the
    angle test matter. Checking the forces first (two contact queries, ~0.1 ms) avoids the
    finger-pose algebra (~1 ms of small torch ops on the CPU) in the common case of no grasp;
    the result is the same tensor either way.
    """
    import torch

    scene, min_force = agent.scene, 0.5  # ManiSkill's default min_force
    left = torch.linalg.norm(scene.get_pairwise_contact_forces(agent.finger1_link, obj), dim=1)
    right = torch.linalg.norm(scene.get_pairwise_contact_forces(agent.finger2_link, obj), dim=1)
    both = (left >= min_force) & (right >= min_force)
    if not bool(both.any()):
        return both
    return agent.is_grasping(obj, min_force=min_force, max_angle=max_angle)


class ManiSkillTask(StageEnv):
    """Base class of the ManiSkill3 tasks (keywords of :class:`~stagegym.core.StageEnv` plus):

    - ``num_envs``: 1 (default) runs ManiSkill's CPU simulation, one env per process
      (parallel envs via ``gym.make_vec(id, num_envs=n, vectorization_mode="async")``).
      ``num_envs > 1`` runs ManiSkill's GPU simulation in one process and needs CUDA: then
      ``reset``/``step`` return batched arrays (observations ``(num_envs, ...)``, reward,
      terminated and truncated ``(num_envs,)``, ``info`` values as arrays), actions are
      ``(num_envs, A)``, ``single_observation_space``/``single_action_space`` describe one
      env, and all envs share the episode clock (no auto-reset: call ``reset()`` when
      ``truncated`` is True).
    - ``sim_backend``: ManiSkill's ``"auto"`` (CPU for one env, CUDA for more), ``"physx_cpu"``
      or ``"physx_cuda"``.
    - ``render_backend``: ``None`` picks SAPIEN's GPU renderer when CUDA is present, else the
      CPU (lavapipe) one; or any ManiSkill ``render_backend`` string.
    - ``shader``: ManiSkill shader pack for the cameras: ``"minimal"`` (ManiSkill's own
      default, 8-bit colour) or ``"default"`` (float colour, other lighting: mean pixel
      difference 34/255). On lavapipe both cost the same (``benchmarks/bench_maniskill.py``);
      the saving is in rendering once per agent step.

    ``proprio`` = robot joint positions and velocities (gripper/finger joints included) and
    the end-effector pose(s) (position + wxyz quaternion). ``state`` (obs modes ``"state"``
    and ``"rgb+state"``) = ManiSkill's own privileged state observation of the task (robot
    state, object poses and the task's goal quantities). Simulator state for replay:
    ManiSkill's ``env.get_state()`` (every actor's pose and velocity, every articulation's
    qpos and qvel), flat float64.

    Example (state only, no renderer, about a second after the first ManiSkill import):
        >>> import gymnasium as gym, stagegym
        >>> env = gym.make("StageGym/PickPlace-v0", obs_mode="state")
        >>> obs, info = env.reset(seed=0)
        >>> sorted(obs), obs["goal"].shape, info["stage"]
        (['goal', 'proprio', 'state'], (3,), 0)
        >>> env.close()
    """

    #: ManiSkill ``robot_uids`` (None: the ManiSkill env fixes its robot itself)
    robot_uids: ClassVar[str | None] = "panda_wristcam"
    #: ManiSkill control mode (the Panda's 7-dim end-effector delta pose + gripper)
    control_mode: ClassVar[str] = "pd_ee_delta_pose"
    #: rebuild the ManiSkill scene on every CPU ``reset`` (``reconfigure=True``). PhysX keeps
    #: internal state across resets that ``get_state`` does not hold (the order of its
    #: contact pairs, measured: the same seed and actions gave the same states up to the
    #: first hand-box contact and then diverged, depending on the episodes run before); a
    #: rebuilt scene makes every episode independent of the env's history, so recorded
    #: actions replay exactly in a fresh env. Costs ~0.2 s per reset (G1 tasks).
    rebuild_on_reset: ClassVar[bool] = False

    def __init__(
        self,
        *,
        num_envs: int = 1,
        sim_backend: str = "auto",
        render_backend: str | None = None,
        shader: str = "minimal",
        **kwargs: Any,
    ) -> None:
        """The ManiSkill keywords above; every other keyword is :class:`StageEnv`'s."""
        num_envs = int(num_envs)
        if num_envs < 1:
            raise ValueError(f"{self.task.id}: num_envs must be >= 1, got {num_envs}")
        if sim_backend == "auto":
            sim_backend = "physx_cpu" if num_envs == 1 else "physx_cuda"
        if num_envs > 1 and "cuda" not in sim_backend and "gpu" not in sim_backend:
            raise ValueError(
                f"{self.task.id}: num_envs={num_envs} needs ManiSkill's GPU simulation "
                f"(sim_backend='physx_cuda'), got sim_backend={sim_backend!r}. On CPU use "
                "num_envs=1 and gym.make_vec(id, num_envs=n, vectorization_mode='async')."
            )
        if "cuda" in sim_backend or "gpu" in sim_backend:
            import torch

            if not torch.cuda.is_available():
                raise ValueError(
                    f"{self.task.id}: num_envs={num_envs} / sim_backend={sim_backend!r} needs a "
                    "CUDA device and this machine has none. On CPU use num_envs=1 and "
                    "gym.make_vec(id, num_envs=n, vectorization_mode='async')."
                )
        self.num_envs = num_envs
        self._sim_backend = sim_backend
        self._render_backend = render_backend
        self._shader = shader
        self._ms: Any = None
        super().__init__(**kwargs)
        if num_envs > 1:
            from gymnasium.vector.utils import batch_space

            self.single_observation_space = self.observation_space
            self.single_action_space = self.action_space
            self.observation_space = batch_space(self.observation_space, num_envs)
            self.action_space = batch_space(self.action_space, num_envs)

    # ----------------------------------------------------------------- building
    @property
    def maniskill_env(self) -> Any:
        """The underlying ManiSkill ``BaseEnv`` (for experts and debugging)."""
        return self._ms

    @property
    def _needs_renderer(self) -> bool:
        return bool(self.cameras) or self.render_mode is not None

    def _ms_kwargs(self, render: bool) -> dict[str, Any]:
        kwargs: dict[str, Any] = {
            "num_envs": self.num_envs,
            "obs_mode": "state" if self.observes_state else "none",
            "reward_mode": "normalized_dense" if self.reward_mode == "dense" else "none",
            "control_mode": self.control_mode,
            "sim_backend": self._sim_backend,
            "render_backend": self._pick_render_backend() if render else "none",
        }
        if self.robot_uids is not None:
            kwargs["robot_uids"] = self.robot_uids
        if render:
            size = self.image_size
            kwargs["sensor_configs"] = {"width": size, "height": size, "shader_pack": self._shader}
            kwargs["human_render_camera_configs"] = {
                "width": FRONT_VIEW_SIZE,
                "height": FRONT_VIEW_SIZE,
                "shader_pack": self._shader,
            }
        return kwargs

    def _pick_render_backend(self) -> str:
        if self._render_backend is not None:
            return self._render_backend
        import torch

        # ManiSkill's own default ("gpu") falls back to the CPU with a warning on every build
        return "gpu" if torch.cuda.is_available() else "cpu"

    def _make_ms(self, render: bool) -> Any:
        global _RENDER_PID
        _import_maniskill()
        from mani_skill.utils.registration import REGISTERED_ENVS

        if render and _RENDER_PID is not None and os.getpid() != _RENDER_PID:
            raise RendererForkError(
                renderer_fork_message(self.task.id, "SAPIEN's renderer", _RENDER_PID)
            )
        cls = REGISTERED_ENVS[self.task.backend_id].cls
        try:
            env = cls(**self._ms_kwargs(render))
        except RuntimeError as exc:
            if any(h.lower() in str(exc).lower() for h in _VULKAN_HINTS):
                raise _vulkan_error(exc) from exc
            raise
        if render:
            _RENDER_PID = os.getpid()
        return env

    def _sim_build(self) -> None:
        # A GPU-batched env is never forked; build it with its renderer right away.
        self._ms = self._make_ms(render=self._needs_renderer and self.num_envs > 1)
        self._ms_renders = self._needs_renderer and self.num_envs > 1
        self._ms_obs: Any = None
        self._ms_info: dict[str, Any] | None = None
        self._ms_reward: Any = None
        self._last_action: Any = None
        # per env: were its contacts left over from before its last reset? (see _flags_batch)
        self._no_stale = np.zeros(self.num_envs, dtype=bool)
        self._no_stale.flags.writeable = False
        self._contacts_stale = self._no_stale
        info = self._ms.get_info()
        self._proprio_dim = int(self._proprio_batch().shape[-1])
        self._goal_dim = int(self._goal_batch().shape[-1]) if self.has_goal else 0
        if self.observes_state:
            self._state_dim = int(self._ms.get_obs(info).shape[-1])

    def _ensure_renderer(self) -> None:
        if self._ms is None:  # closed: a later reset() builds the simulator again
            self._ms = self._make_ms(render=self._needs_renderer)
            self._ms_renders = self._needs_renderer
        if self._ms_renders or not self._needs_renderer:
            return
        self._ms.close()
        self._ms = self._make_ms(render=True)
        self._ms_renders = True

    def close(self) -> None:
        if self._ms is not None:
            self._ms.close()
            self._ms = None
        super().close()

    # ----------------------------------------------------------------- batched helpers
    def _info_now(self) -> dict[str, Any]:
        if self._ms_info is None:
            self._ms_info = self._ms.get_info()
        return self._ms_info

    def _invalidate(self) -> None:
        self._ms_obs = self._ms_info = self._ms_reward = None

    def _flags_batch(self) -> dict[str, np.ndarray]:
        flags = self._task_flags(self._ms, self._info_now())
        out = {name: _to_numpy(flags[name]).astype(bool).reshape(-1) for name in flags}
        if self._contacts_stale.any():
            # PhysX (CPU and GPU) keeps the contacts of the last simulated step until the next
            # one, so right after reset ``is_grasping`` reads the previous episode's final
            # grasp. No task starts with an object in hand: grasp flags are False in the envs
            # just reset until their first step.
            for name in out:
                if name.endswith("_grasped"):
                    out[name] = out[name] & ~self._contacts_stale
        return out

    def _proprio_batch(self) -> np.ndarray:
        robot = self._ms.agent.robot
        parts = [robot.get_qpos(), robot.get_qvel()]
        parts += [pose.raw_pose for pose in self._ee_poses(self._ms)]
        return np.concatenate([_to_numpy(p).reshape(self.num_envs, -1) for p in parts], axis=1)

    def _goal_batch(self) -> np.ndarray:
        return _to_numpy(self._goal(self._ms)).reshape(self.num_envs, -1)

    def _state_batch(self) -> np.ndarray:
        if self._ms_obs is None:
            self._ms_obs = self._ms.get_obs(self._info_now())
        return _to_numpy(self._ms_obs).reshape(self.num_envs, -1)

    def _dense_batch(self) -> np.ndarray:
        if self._ms_reward is None:
            info = self._info_now()
            self._ms_reward = self._ms.get_reward(obs=None, action=self._last_action, info=info)
        return _to_numpy(self._ms_reward).astype(np.float64).reshape(-1)

    def _render_batch(self) -> dict[str, np.ndarray]:
        self._ensure_renderer()
        ms = self._ms
        # the documented list of objects hidden from observations (e.g. PickCube's goal)
        for obj in ms._hidden_objects:
            obj.hide_visual()
        ms.scene.update_render(update_sensors=True, update_human_render_cameras=False)
        sensors = [ms.scene.sensors[CAMERA_UIDS[cam]] for cam in self.cameras]
        for sensor in sensors:  # capture() only submits; fetching all after lets them overlap
            sensor.capture()
        images = {}
        for cam, sensor in zip(self.cameras, sensors, strict=True):
            rgb = sensor.get_obs(rgb=True, depth=False, position=False, segmentation=False)
            images[cam] = _to_numpy(rgb["rgb"])
        return images

    # ----------------------------------------------------------------- StageEnv hooks
    def _sim_reset(self, seed: int, options: dict[str, Any]) -> None:
        self._ensure_renderer()
        self._invalidate()
        options = dict(options)
        if self.rebuild_on_reset and self.num_envs == 1:
            options.setdefault("reconfigure", True)
        self._ms_obs, self._ms_info = self._ms.reset(seed=seed, options=options)
        self._last_action = None
        self._contacts_stale = self._contacts_stale | _reset_env_mask(self.num_envs, options)

    def _sim_step(self, action: np.ndarray) -> None:
        self._contacts_stale = self._no_stale
        self._last_action = action
        obs, reward, _, _, info = self._ms.step(action)
        self._ms_obs, self._ms_reward, self._ms_info = obs, reward, info

    def _sim_evaluate(self) -> Mapping[str, bool]:
        return {name: bool(v[0]) for name, v in self._flags_batch().items()}

    def _sim_render_cameras(self) -> Mapping[str, np.ndarray]:
        return {cam: img[0] for cam, img in self._render_batch().items()}

    def _sim_render_front(self) -> np.ndarray:
        self._ensure_renderer()
        return _to_numpy(self._ms.render_rgb_array())[0]

    def _sim_proprio(self) -> np.ndarray:
        return self._proprio_batch()[0]

    def _sim_proprio_dim(self) -> int:
        return self._proprio_dim

    def _sim_goal(self) -> np.ndarray:
        return self._goal_batch()[0]

    def _sim_goal_dim(self) -> int:
        return self._goal_dim

    def _sim_privileged_state(self) -> np.ndarray:
        return self._state_batch()[0]

    def _sim_state_dim(self) -> int:
        return self._state_dim

    def _sim_dense_reward(self) -> float:
        return float(self._dense_batch()[0])

    def _sim_get_state(self) -> np.ndarray:
        return _to_numpy(self._ms.get_state())[0].astype(np.float64)

    def _sim_set_state(self, state: np.ndarray) -> None:
        import torch

        flat = torch.as_tensor(np.asarray(state, np.float32).reshape(self.num_envs, -1))
        self._ms.set_state(flat.to(self._ms.device))
        self._invalidate()

    def evaluate(self) -> dict[str, bool]:
        # public helpers read the simulator afresh (it may have been changed directly, e.g. by
        # set_pose); step() reuses what ManiSkill's own step just computed
        self._invalidate()
        return super().evaluate()

    def observe(self) -> dict[str, np.ndarray]:
        self._invalidate()
        return super().observe()

    # ----------------------------------------------------------------- task hooks
    def _task_flags(self, ms: Any, info: dict[str, Any]) -> dict[str, Any]:
        """Raw stage flags as batched bool tensors, from ManiSkill's ``evaluate()`` ``info``."""
        raise NotImplementedError

    def _ee_poses(self, ms: Any) -> list[Any]:
        """End-effector poses that go into ``proprio``."""
        return [ms.agent.tcp.pose]

    def _goal(self, ms: Any) -> Any:
        raise NotImplementedError

    # ----------------------------------------------------------------- batched API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        if self.num_envs == 1:
            return super().reset(seed=seed, options=options)
        self._begin_episode(seed, options)
        flags = self._flags_batch()
        stages = self._stages(flags)
        self._max_stages = stages.copy()
        return self._observe_batch(), self._info_batch(flags, stages)

    def step(self, action: np.ndarray) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        if self.num_envs == 1:
            return super().step(action)
        self._advance(action)
        flags = self._flags_batch()
        stages = self._stages(flags)
        self._max_stages = np.maximum(self._max_stages, stages)
        success = flags["success"]
        reward = np.asarray(self._select_reward(stages, success, self._dense_batch), np.float32)
        terminated = success & self.terminate_on_success
        truncated = np.full(self.num_envs, self._elapsed >= self.horizon)
        return self._observe_batch(), reward, terminated, truncated, self._info_batch(flags, stages)

    def _stages(self, flags: dict[str, np.ndarray]) -> np.ndarray:
        return np.array(
            [
                stage_reward({k: v[i] for k, v in flags.items()}, self.stage_names)
                for i in range(self.num_envs)
            ],
            dtype=np.int64,
        )

    def _check_action(self, action: Any) -> Any:
        checked = super()._check_action(action)  # action_space is batched when num_envs > 1
        if self.num_envs == 1:
            return checked
        import torch

        return torch.as_tensor(checked, device=self._ms.device)

    def _observe_batch(self) -> dict[str, np.ndarray]:
        return self._assemble_obs(
            self._render_batch, self._proprio_batch, self._goal_batch, self._state_batch
        )

    def _info_batch(self, flags: dict[str, np.ndarray], stages: np.ndarray) -> dict[str, Any]:
        return {
            "stage": stages,
            "success": flags["success"].copy(),
            "is_success": flags["success"].copy(),
            "max_stage": self._max_stages.copy(),
            "stage_flags": {name: flags[name].copy() for name in self.stage_names},
            "seed": self._episode_seed,
        }


# --------------------------------------------------------------------------- Panda tasks


class PegInsertion(ManiSkillTask):
    """Insert a peg sideways into a box's hole (ManiSkill ``PegInsertionSide-v1``, Panda).

    **Task Description:** pick up an orange-white peg and insert its orange end into the hole
    of a box lying on the table. Action: ``pd_ee_delta_pose`` (xyz delta up to 0.1 m and
    XYZ-euler rotation delta up to 0.1 rad per control step, in the robot base frame) +
    gripper (-1 closed, 1 open).

    **Randomizations:** (ManiSkill's) peg half-length uniform in [0.085, 0.125] m and radius
    in [0.015, 0.025] m, redrawn with the scene on every ``reset`` (the box's hole has the same
    radius + 3 mm clearance and a random centre offset); peg xy in [-0.1, 0.1] x [-0.3, 0],
    yaw within pi/2 +- pi/3; box xy in [-0.05, 0.05] x [0.2, 0.4], yaw within pi/2 +- pi/8;
    robot joints with N(0, 0.02) noise.

    **Success Conditions:** ManiSkill's ``success``: the peg head, in the hole's frame, is at
    x >= -0.015 m (inserted at least half way) and within the hole radius in y and z.

    **Stages:** (1) ``peg_grasped``: ``agent.is_grasping(peg, max_angle=20)`` (contact force
    >= 0.5 N on both fingers, at most 20 degrees off the closing direction: the grasp test of
    ManiSkill's own dense reward); (2) ``peg_aligned``: the peg is grasped and both the peg
    head and the peg centre lie within 0.01 m of the hole axis (the yz distance in the goal
    pose's frame; ManiSkill's dense reward's ``pre_inserted`` test); (3) ``success``.

    Cameras: ``base`` (side view of the peg and box) and ``hand`` (wrist camera). The hole is
    visible, so there is no ``goal`` key.
    """

    task = TASKS["StageGym/PegInsertion-v0"]
    available_cameras = ("base", "hand")

    def _task_flags(self, ms: Any, info: dict[str, Any]) -> dict[str, Any]:
        import torch

        grasped = _panda_is_grasping(ms.agent, ms.peg, max_angle=20)
        if not bool(grasped.any()):  # skip the pose algebra (~1 ms on the CPU) when it can't hold
            aligned = grasped.clone()
        else:
            goal_inv = ms.goal_pose.inv()
            head_yz = torch.linalg.norm((goal_inv * ms.peg_head_pose).p[:, 1:], dim=1)
            centre_yz = torch.linalg.norm((goal_inv * ms.peg.pose).p[:, 1:], dim=1)
            aligned = grasped & (head_yz < 0.01) & (centre_yz < 0.01)
        return {"peg_grasped": grasped, "peg_aligned": aligned, "success": info["success"]}


class PickPlace(ManiSkillTask):
    """Pick up a cube and hold it at a goal position in the air (ManiSkill ``PickCube-v1``).

    **Task Description:** grasp a red 4 cm cube and move it to a goal position. The goal is
    ManiSkill's green sphere, which is *hidden from the cameras*, so the observation carries
    it as ``goal`` (xyz in the world frame). Action: ``pd_ee_delta_pose`` + gripper.

    **Randomizations:** (ManiSkill's) cube xy uniform in [-0.1, 0.1]^2 on the table, random
    yaw; goal xy uniform in [-0.1, 0.1]^2 and height in [0, 0.3] m above the cube's rest
    height; robot joints with N(0, 0.02) noise.

    **Success Conditions:** ManiSkill's ``success``: the cube centre is within 0.025 m of the
    goal (``is_obj_placed``) and the robot is static (every arm joint speed <= 0.2 rad/s).

    **Stages:** (1) ``cube_grasped``: ManiSkill's ``is_grasped`` (``agent.is_grasping(cube)``:
    >= 0.5 N on both fingers within 85 degrees of the closing direction); (2)
    ``cube_near_goal``: ManiSkill's ``is_obj_placed`` (cube within 0.025 m of the goal);
    (3) ``success`` (placed and the robot static). ``stage_progress()``: minus the TCP-cube
    distance, then minus the cube-goal distance, then minus the fastest arm joint's speed.

    Cameras: ``base`` and ``hand`` (wrist camera).
    """

    task = TASKS["StageGym/PickPlace-v0"]
    available_cameras = ("base", "hand")
    has_goal = True

    def _task_flags(self, ms: Any, info: dict[str, Any]) -> dict[str, Any]:
        return {
            "cube_grasped": info["is_grasped"],
            "cube_near_goal": info["is_obj_placed"],
            "success": info["success"],
        }

    def _goal(self, ms: Any) -> Any:
        return ms.goal_site.pose.p

    def _sim_stage_progress(self, stage: int) -> float:
        ms = self._ms
        cube = _to_numpy(ms.cube.pose.p)[0]
        if stage == 0:
            return -float(np.linalg.norm(_to_numpy(ms.agent.tcp.pose.p)[0] - cube))
        if stage == 1:
            return -float(np.linalg.norm(cube - _to_numpy(ms.goal_site.pose.p)[0]))
        arm_speed = np.abs(_to_numpy(ms.agent.robot.get_qvel())[0, :-2])  # what "static" bounds
        return -float(arm_speed.max())


class StackCube(ManiSkillTask):
    """Stack a red cube on a green cube (ManiSkill ``StackCube-v1``, Panda).

    **Task Description:** pick up the red cube A and place it on the green cube B, then let
    go. Action: ``pd_ee_delta_pose`` + gripper.

    **Randomizations:** (ManiSkill's) both 4 cm cubes get a random yaw and non-colliding xy
    positions in a [-0.1, 0.1] x [-0.2, 0.2] region around a random centre in
    [-0.1, 0.1]^2; robot joints with N(0, 0.02) noise.

    **Success Conditions:** ManiSkill's ``success``: A is on B (``is_cubeA_on_cubeB``), A is
    static (linear speed <= 0.01 m/s, angular <= 0.5 rad/s) and A is not grasped.

    **Stages:** (1) ``cubeA_grasped``: ManiSkill's ``is_cubeA_grasped``
    (``agent.is_grasping(cubeA)``); (2) ``cubeA_above_cubeB``: ManiSkill's
    ``is_cubeA_on_cubeB``: A's centre is within ``|half_size_xy| + 0.005`` (0.0333 m) of B's in
    xy and 0.04 +- 0.005 m above it; (3) ``success`` (released and static on B).

    Cameras: ``base`` and ``hand`` (wrist camera). Both cubes are visible: no ``goal`` key.
    """

    task = TASKS["StageGym/StackCube-v0"]
    available_cameras = ("base", "hand")

    def _task_flags(self, ms: Any, info: dict[str, Any]) -> dict[str, Any]:
        return {
            "cubeA_grasped": info["is_cubeA_grasped"],
            "cubeA_above_cubeB": info["is_cubeA_on_cubeB"],
            "success": info["success"],
        }


#: PokeCube: the peg head counts as touching the cube within this xy distance of the cube's
#: centre (cube half size 0.02 m + 0.005 m: the distance term of ManiSkill's ``is_peg_cube_fit``)
POKE_TOUCH_DISTANCE = 0.025


class PokeCube(ManiSkillTask):
    """Use a peg to push a cube onto a goal region (ManiSkill ``PokeCube-v1``, Panda).

    **Task Description:** grasp a blue peg lying on the table and poke a red cube with it so
    that the cube slides onto the red/white target. Action: ``pd_ee_delta_pose`` + gripper.

    **Randomizations:** (ManiSkill's) peg xy uniform in [-0.1, 0.1]^2 (lying along x); the cube
    0.22 m further along x, y uniform in [-0.1, 0.1], yaw in [-pi/6, pi/6]; the goal 0.1 m
    beyond the cube along x; robot joints with N(0, 0.02) noise.

    **Success Conditions:** ManiSkill's ``success``: the cube's xy is within 0.05 m of the goal
    centre (``is_cube_placed``) and the robot is static (arm joint speeds <= 0.2 rad/s).

    **Stages:** (1) ``peg_grasped``: ManiSkill's ``is_peg_grasped``
    (``agent.is_grasping(peg)``); (2) ``peg_touching_cube``: the peg is grasped and the peg
    head's xy is within :data:`POKE_TOUCH_DISTANCE` (0.025 m) of the cube centre's xy
    (ManiSkill's ``head_to_cube_dist``; ManiSkill's ``is_peg_cube_fit`` additionally asks for
    a yaw difference < 0.05 rad, which a push does not need); (3) ``success``.

    Cameras: ``base`` and ``hand`` (wrist camera). The target is visible: no ``goal`` key.
    """

    task = TASKS["StageGym/PokeCube-v0"]
    available_cameras = ("base", "hand")

    def _task_flags(self, ms: Any, info: dict[str, Any]) -> dict[str, Any]:
        grasped = info["is_peg_grasped"]
        touching = grasped & (info["head_to_cube_dist"] <= POKE_TOUCH_DISTANCE)
        return {"peg_grasped": grasped, "peg_touching_cube": touching, "success": info["success"]}


#: LiftPegUpright: the peg counts as upright when its long axis is within this angle (rad)
#: of the vertical
UPRIGHT_TILT = 0.1


class LiftPegUpright(ManiSkillTask):
    """Stand a lying peg upright on the table (ManiSkill ``LiftPegUpright-v1``, Panda).

    **Task Description:** a red/blue peg (half-length 0.12 m, half-width 0.025 m) lies on the
    table; move it to any upright pose standing on the table. Action: ``pd_ee_delta_pose`` +
    gripper.

    **Randomizations:** (ManiSkill's) peg xy uniform in [-0.1, 0.1]^2, lying along x; robot
    joints with N(0, 0.02) noise.

    **Success Conditions:** ManiSkill's ``success``: the peg's XYZ-euler z angle is within 0.08
    rad of +-pi/2 and its centre is within 0.005 m of 0.12 m above the table.

    **Stages:** (1) ``peg_grasped``: ``agent.is_grasping(peg)`` (>= 0.5 N on both fingers
    within 85 degrees of the closing direction); (2) ``peg_upright``: the peg's long axis is
    within :data:`UPRIGHT_TILT` (0.1 rad) of the vertical, held or not (the orientation term
    of ManiSkill's dense reward, ``|axis . z|``, >= cos 0.1); (3) ``success``
    (upright *and* standing on the table).

    Cameras: ``base`` and ``hand`` (wrist camera).
    """

    task = TASKS["StageGym/LiftPegUpright-v0"]
    available_cameras = ("base", "hand")

    def _task_flags(self, ms: Any, info: dict[str, Any]) -> dict[str, Any]:
        from mani_skill.utils.geometry.rotation_conversions import quaternion_to_matrix

        axis_z = quaternion_to_matrix(ms.peg.pose.q)[:, 2, 0]  # world z of the peg's x axis
        upright = axis_z.abs() >= float(np.cos(UPRIGHT_TILT))
        return {
            "peg_grasped": _panda_is_grasping(ms.agent, ms.peg),
            "peg_upright": upright,
            "success": info["success"],
        }


# --------------------------------------------------------------------------- G1 humanoid


class _G1Task(ManiSkillTask):
    # The ManiSkill envs fix the robot (upper-body G1 with a head camera); its first control
    # mode is the 25-joint delta position controller with actions normalised to [-1, 1]
    # (0.2 rad per control step for the 11 body/arm joints, 0.5 rad for the 14 finger joints).
    robot_uids = None
    control_mode = "pd_joint_delta_pos"
    available_cameras = ("head", "base")
    # contact-rich two-hand grasps: TransportBox demos did not replay (2 of 5) without it
    rebuild_on_reset = True

    def _ee_poses(self, ms: Any) -> list[Any]:
        return [ms.agent.right_tcp.pose, ms.agent.left_tcp.pose]


#: HumanoidPlaceApple: the apple counts as above the bowl within this xy distance (m) of the
#: bowl's centre (the radius of ManiSkill's own "apple in bowl" test)
APPLE_ABOVE_BOWL_XY = 0.05


class HumanoidPlaceApple(_G1Task):
    """A Unitree G1 puts an apple into a bowl (ManiSkill ``UnitreeG1PlaceAppleInBowl-v1``).

    **Task Description:** the upper-body G1 (legs fixed, standing at a kitchen counter) grabs
    an apple with its right hand and places it in a bowl to its right. Action: 25 joint
    position deltas (torso, both arms, both hands), normalised to [-1, 1].

    **Randomizations:** (ManiSkill's) apple and bowl xy each uniform within +-0.025 m of their
    nominal positions; apple yaw random.

    **Success Conditions:** ManiSkill's ``success``: the apple is within 0.05 m of the bowl's
    position and the right hand is outside the bowl, at least 0.125 m above it.

    **Stages:** (1) ``apple_grasped``: ManiSkill's ``is_grasped``
    (``right_hand_is_grasping(apple, max_angle=110)``: >= 0.5 N of contact between the apple
    and the thumb tip ``right_two_link`` and between it and a finger tip, ``right_four_link``
    or ``right_six_link``, each within 110 degrees of the link's opening direction; a real
    grasp is needed, an apple placed in the closed hand sets no contact); (2)
    ``apple_above_bowl``: the apple's xy is within :data:`APPLE_ABOVE_BOWL_XY` (0.05 m) of
    the bowl's xy, at any height (held over it or lying in it); (3) ``success``.

    Cameras: ``head`` (robot head camera) and ``base`` (ManiSkill's fixed scene camera).
    ``proprio`` carries both hands' tcp poses. Expert:
    :class:`~stagegym.experts.humanoid.HumanoidPlaceAppleExpert`.
    """

    task = TASKS["StageGym/HumanoidPlaceApple-v0"]

    def _task_flags(self, ms: Any, info: dict[str, Any]) -> dict[str, Any]:
        import torch

        xy = torch.linalg.norm(ms.apple.pose.p[:, :2] - ms.bowl.pose.p[:, :2], dim=1)
        return {
            "apple_grasped": info["is_grasped"],
            "apple_above_bowl": xy <= APPLE_ABOVE_BOWL_XY,
            "success": info["success"],
        }


class HumanoidTransportBox(_G1Task):
    """A Unitree G1 carries a box from one table to the other (``UnitreeG1TransportBox-v1``).

    **Task Description:** the upper-body G1 stands between two tables, grasps a box on the
    table at its right with both hands, turns at the torso and puts the box on the table at its
    left ("table 2" in StageGym's task table; ManiSkill names it ``table-1``, at y = +0.66 m).
    Action: 25 joint position deltas, normalised to [-1, 1].

    **Randomizations:** (ManiSkill's) box xy offset uniform in [-0.05, 0.2] x [-0.05, 0.05] m
    around (-0.1, -0.37), yaw in [0, pi/6].

    **Success Conditions:** ManiSkill's ``success``: the box is not grasped and rests on the
    destination table (box centre 0.750-0.751 m high and inside |x| < 0.78 m,
    0.3 < y < 1.0 m).

    **Stages:** (1) ``box_grasped``: ManiSkill's ``box_grasped`` (both hands press the box with
    > 10 N, through the palm or fingers 3 and 5, with both tcps below the box's grasp points +
    0.04 m); (2) ``box_above_table2``: ManiSkill's ``box_at_correct_table_xy`` (the box centre's
    xy is over the destination table, |x| < 0.78 m and 0.3 < y < 1.0 m, at any height);
    (3) ``success``.

    The box (4.1 kg, friction 0.3) only stays between two palms pressing with ~100 N or more;
    ``success`` needs no ``box_grasped`` before it (measured: a box carried with the tcps
    above the grasp points + 0.04 m never sets it and still counts).

    Cameras: ``head`` and ``base`` (ManiSkill's fixed scene camera). Expert:
    :class:`~stagegym.experts.humanoid.HumanoidTransportBoxExpert`.
    """

    task = TASKS["StageGym/HumanoidTransportBox-v0"]

    def _task_flags(self, ms: Any, info: dict[str, Any]) -> dict[str, Any]:
        return {
            "box_grasped": info["box_grasped"],
            "box_above_table2": info["box_at_correct_table_xy"],
            "success": info["success"],
        }
