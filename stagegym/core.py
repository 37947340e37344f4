"""The step contract every StageGym task shares, written once.

:class:`StageEnv` turns a simulator adapter into a StageGym task: it builds the observation
dict (``rgb_<camera>`` uint8 HWC images, ``proprio`` float32, optional ``goal`` and
``state``), validates actions, applies the action repeat and the horizon, computes the stage
reward from the stage flags (each OR-ed with success), implements the reward modes and fills
``info``. A backend adapter only implements the ``_sim_*`` hooks.

Observation modes (``obs_mode``, named as in ManiSkill):

- ``"rgb"`` (the default): ``rgb_<camera>`` images of ``cameras`` and ``proprio``;
- ``"state"``: ``proprio`` and the privileged ``state`` vector; nothing is rendered (no
  camera is built unless ``render_mode`` asks :meth:`StageEnv.render` for a front view);
- ``"rgb+state"``: the images, ``proprio`` and ``state``.

Tasks whose goal is not visible add ``goal`` in every mode. ``"state"`` observes no camera,
so ``cameras=`` is for the two image modes: ``cameras=()`` with an image mode and
non-empty ``cameras=`` with ``"state"`` are refused.
"""

from __future__ import annotations

import difflib
import importlib
import importlib.util
import inspect
import sys
from collections.abc import Callable, Mapping, Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from stagegym.errors import SimulatorNotInstalledError
from stagegym.specs import BACKENDS, TaskSpec

__all__ = [
    "OBS_MODES",
    "REWARD_MODES",
    "STATE_OBS_MODES",
    "StageEnv",
    "check_simulator_installed",
    "is_image_key",
    "parse_bool",
    "require_simulator",
    "resolve_obs_mode",
    "stage_reward",
    "with_task_cameras",
]

REWARD_MODES = ("stages", "success", "dense")
OBS_MODES = ("rgb", "state", "rgb+state")
#: the observation modes whose observations hold the privileged ``state`` vector
STATE_OBS_MODES = ("state", "rgb+state")


def is_image_key(key: str) -> bool:
    """Whether an observation key holds camera images (``rgb_<camera>``): the one test every
    consumer of StageGym observations (encoders, demo files, videos) uses.

    Example:
        >>> [key for key in ("proprio", "rgb_top", "state", "rgb_hand") if is_image_key(key)]
        ['rgb_top', 'rgb_hand']
    """
    return key.startswith("rgb_")


def resolve_obs_mode(
    task_id: str,
    obs_mode: str,
    cameras: str | Sequence[str] | None,
    default_cameras: Sequence[str],
) -> tuple[str, tuple[str, ...]]:
    """The observation mode and the cameras an env made with ``obs_mode`` and ``cameras``
    observes (``cameras=None``: ``default_cameras`` in the image modes; see the module
    docstring).

    Example:
        >>> resolve_obs_mode("StageGym/ToyPickPlace-v0", "state", None, ("top", "hand"))
        ('state', ())
        >>> resolve_obs_mode("StageGym/ToyPickPlace-v0", "rgb+state", "top", ("top", "hand"))
        ('rgb+state', ('top',))
    """
    if obs_mode not in OBS_MODES:
        raise ValueError(f"{task_id}: obs_mode must be one of {OBS_MODES}, got {obs_mode!r}")
    if isinstance(cameras, str):
        cameras = (cameras,)
    if obs_mode == "state":
        if cameras:
            raise ValueError(
                f"{task_id}: obs_mode='state' observes no camera, got cameras={list(cameras)}; "
                "use obs_mode='rgb+state' for the images beside proprio + state"
            )
        return "state", ()
    cameras = tuple(default_cameras if cameras is None else cameras)
    if not cameras:
        raise ValueError(
            f"{task_id}: obs_mode={obs_mode!r} with cameras=() has no observation images; "
            "use obs_mode='state' for proprio + privileged state without cameras"
        )
    return obs_mode, cameras


def with_task_cameras(kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """``gym.make`` kwargs observing the task's default cameras: ``cameras`` dropped and
    ``obs_mode="state"`` turned into ``"rgb+state"`` (the ``state`` key kept beside the
    images), e.g. a state-only expert's kwargs for a video.

    Example:
        >>> with_task_cameras({"obs_mode": "state", "cameras": (), "image_size": 64})
        {'obs_mode': 'rgb+state', 'image_size': 64}
    """
    observed = {key: value for key, value in kwargs.items() if key != "cameras"}
    if observed.get("obs_mode") == "state":
        observed["obs_mode"] = "rgb+state"
    return observed


def renderer_fork_message(task_id: str, renderer: str, parent_pid: int) -> str:
    """The one explanation of :class:`RendererForkError`, shared by every backend."""
    return (
        f"{task_id}: this process was forked from process {parent_pid} after that one had "
        f"initialised {renderer}, which does not survive fork(). Create rendering envs in the "
        "workers only, or start them with multiprocessing's 'spawn'/'forkserver' context, "
        "e.g. gym.make_vec(id, num_envs=n, vectorization_mode='async', "
        "vector_kwargs={'context': 'spawn'})."
    )


def check_simulator_installed(backend: str, task: str = "", also: Sequence[str] = ()) -> None:
    """Raise :class:`SimulatorNotInstalledError` naming the pip extra when the simulator
    module of ``backend`` (or a module in ``also``, e.g. ``mujoco``) cannot be found.

    Looks the modules up without importing them, so it can run before set-up that must
    precede the import (MuJoCo reads ``MUJOCO_GL`` when first imported): a missing extra is
    then reported as such, not as whatever that set-up fails on without it."""
    module, extra, label = BACKENDS[backend]
    if module is None:
        return
    for name in (module, *also):
        try:
            found = importlib.util.find_spec(name) is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            who = f"{task} needs" if task else "This task needs"
            raise SimulatorNotInstalledError(
                f"{who} {label} (no module named {name!r}). "
                f"Install it with: pip install 'stagegym[{extra}]'"
            )


def require_simulator(backend: str, task: str = "") -> Any:
    """Import and return the simulator module of ``backend`` or raise a clear error."""
    module, extra, label = BACKENDS[backend]
    if module is None:
        return None
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        who = f"{task} needs" if task else "This task needs"
        raise SimulatorNotInstalledError(
            f"{who} {label} ({module!r} failed to import: {exc}). "
            f"Install it with: pip install 'stagegym[{extra}]'"
        ) from exc


def stage_reward(flags: Mapping[str, bool], stage_names: Sequence[str]) -> int:
    """Number of stage conditions that hold, each OR-ed with success (``stage_names[-1]``).

    Example:
        >>> stage_reward({"grasped": False, "aligned": True, "success": False},
        ...              ("grasped", "aligned", "success"))
        1
        >>> stage_reward({"grasped": False, "aligned": False, "success": True},
        ...              ("grasped", "aligned", "success"))
        3
    """
    success = bool(flags[stage_names[-1]])
    return sum(bool(flags[name]) or success for name in stage_names)


#: the largest square image an env renders: one 2048 px RGB frame is 12 MiB per camera per
#: step, already more than any replay buffer here can hold for long; beyond it is a typo
MAX_IMAGE_SIZE = 2048


def _check_image_size(task_id: str, value: Any) -> int:
    """``value`` as a whole number of pixels in ``[8, MAX_IMAGE_SIZE]``, or a ValueError
    naming the parameter (a float with a fraction is refused, not cut)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer | float | np.floating):
        raise ValueError(
            f"{task_id}: image_size must be an integer number of pixels, got {value!r}"
        )
    if float(value) != int(value):
        raise ValueError(f"{task_id}: image_size must be a whole number of pixels, got {value!r}")
    size = int(value)
    if not 8 <= size <= MAX_IMAGE_SIZE:
        raise ValueError(f"{task_id}: image_size must be in [8, {MAX_IMAGE_SIZE}], got {size}")
    return size


def parse_bool(value: Any, name: str) -> bool:
    """``value`` of the boolean keyword ``name`` as a bool: a bool, 0 or 1, or one of the
    strings ``"true"``/``"false"``/``"1"``/``"0"`` (any case, as a command line or a JSON
    file spells it); anything else is a ``ValueError`` naming ``name`` (``bool("false")`` is
    True, so a string is never passed to ``bool``).

    Example:
        >>> parse_bool("False", "terminate_on_success"), parse_bool(1, "x")
        (False, True)
        >>> parse_bool("no", "terminate_on_success")  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        ValueError: terminate_on_success must be a bool (True/False, or ...), got 'no'
    """
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer) and int(value) in (0, 1):
        return bool(value)
    if isinstance(value, str) and value.lower() in ("true", "false", "1", "0"):
        return value.lower() in ("true", "1")
    raise ValueError(
        f"{name} must be a bool (True/False, or 'true'/'false'/'1'/'0'), got {value!r}"
    )


class StageEnv(gym.Env):
    """Base class of every StageGym task (see the module docstring for the contract).

    Subclasses set :attr:`task` and implement the ``_sim_*`` hooks. Constructor keywords:

    - ``obs_mode``: ``"rgb"`` (cameras + proprio, default), ``"state"`` (proprio + the
      privileged ``state`` vector, nothing rendered) or ``"rgb+state"`` (all three); see the
      module docstring.
    - ``image_size``, ``cameras``: override the task table's defaults (image modes).
    - ``reward_mode``: ``"stages"`` (default, ``r_t in {0..N}``), ``"success"`` (0/1) or
      ``"dense"`` (the simulator's own dense reward).
    - ``terminate_on_success``: end the episode (``terminated=True``) at success.
    - ``render_mode``: ``"rgb_array"`` for a front view from :meth:`render`.

    Example:
        >>> import gymnasium as gym, stagegym
        >>> env = gym.make("StageGym/ToyPickPlace-v0")
        >>> obs, info = env.reset(seed=0)
        >>> sorted(obs), obs["rgb_top"].shape, info["stage"]
        (['proprio', 'rgb_hand', 'rgb_top'], (64, 64, 3), 0)
        >>> env.unwrapped.num_stages
        2
        >>> obs, info = gym.make("StageGym/ToyPickPlace-v0", obs_mode="state").reset(seed=0)
        >>> sorted(obs), obs["state"].shape
        (['proprio', 'state'], (10,))
    """

    task: ClassVar[TaskSpec]
    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 10}
    #: cameras the adapter can render (defaults to the table's cameras)
    available_cameras: ClassVar[tuple[str, ...] | None] = None
    #: whether the task exposes a ``goal`` observation key (goal not visible in the images)
    has_goal: ClassVar[bool] = False
    #: modules the simulator needs beside its own (looked up before ``_sim_prepare`` runs)
    _sim_modules: ClassVar[tuple[str, ...]] = ()

    def __new__(cls, *args: Any, **kwargs: Any) -> StageEnv:
        # Name a mistyped keyword (and the closest accepted one) instead of Python's terse
        # "unexpected keyword argument" deep inside gym.make.
        accepted = _accepted_keywords(cls)
        for key in kwargs:
            if key not in accepted:
                close = difflib.get_close_matches(key, accepted, n=1)
                hint = f" Did you mean {close[0]!r}?" if close else ""
                raise TypeError(
                    f"{cls.task.id} got an unexpected keyword argument {key!r}.{hint} "
                    f"Accepted: {', '.join(accepted)}"
                )
        return super().__new__(cls)

    def __init__(
        self,
        *,
        obs_mode: str = "rgb",
        image_size: int | None = None,
        cameras: Sequence[str] | None = None,
        reward_mode: str = "stages",
        terminate_on_success: bool = False,
        render_mode: str | None = None,
    ) -> None:
        spec = self.task
        obs_mode, cameras = resolve_obs_mode(spec.id, obs_mode, cameras, spec.cameras)
        if reward_mode not in REWARD_MODES:
            raise ValueError(f"reward_mode must be one of {REWARD_MODES}, got {reward_mode!r}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )
        available = self.available_cameras or spec.cameras
        unknown = [c for c in cameras if c not in available]
        if unknown:
            raise ValueError(
                f"{spec.id}: unknown camera(s) {unknown}; available: {list(available)}"
            )
        if len(set(cameras)) != len(cameras):
            raise ValueError(f"{spec.id}: duplicate cameras in {cameras}")
        image_size = _check_image_size(
            spec.id, spec.image_size if image_size is None else image_size
        )

        self.obs_mode = obs_mode
        self.reward_mode = reward_mode
        self.terminate_on_success = parse_bool(
            terminate_on_success, f"{spec.id}: terminate_on_success"
        )
        self.render_mode = render_mode
        self.cameras = cameras
        self.image_size = image_size
        self.num_stages = spec.num_stages
        self.stage_names = spec.stage_names
        self.horizon = spec.horizon
        self._time_limit_checked = False
        self.action_repeat = spec.action_repeat

        check_simulator_installed(spec.backend, spec.id, self._sim_modules)
        self._sim_prepare()
        require_simulator(spec.backend, spec.id)
        self._sim_build()

        self.action_space = spaces.Box(-1.0, 1.0, (spec.action_dim,), np.float32)
        obs_spaces: dict[str, spaces.Space] = {
            f"rgb_{cam}": spaces.Box(0, 255, (image_size, image_size, 3), np.uint8)
            for cam in cameras
        }
        obs_spaces["proprio"] = _vector_box(self._sim_proprio_dim())
        if self.has_goal:
            obs_spaces["goal"] = _vector_box(self._sim_goal_dim())
        if self.observes_state:
            obs_spaces["state"] = _vector_box(self._sim_state_dim())
        self.observation_space = spaces.Dict(obs_spaces)

        self._elapsed = 0
        self._max_stage = 0
        self._episode_seed: int | None = None
        self._needs_reset = True

    # ----------------------------------------------------------------- Gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        self._begin_episode(seed, options)
        flags = self._flags()
        stage = stage_reward(flags, self.stage_names)
        self._max_stage = stage
        return self._observe(), self._info(flags, stage)

    def step(
        self, action: np.ndarray
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        self._advance(action)
        flags = self._flags()
        stage = stage_reward(flags, self.stage_names)
        self._max_stage = max(self._max_stage, stage)
        success = bool(flags["success"])
        reward = float(self._select_reward(stage, success, self._sim_dense_reward))
        terminated = self.terminate_on_success and success
        truncated = self._elapsed >= self.horizon
        return self._observe(), reward, terminated, truncated, self._info(flags, stage)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn(f"{self.task.id}: render() called with render_mode=None")
            return None
        return self._sim_render_front()

    # ----------------------------------------------------------------- properties for tools
    @property
    def episode_seed(self) -> int | None:
        """The seed of the current episode (drawn at reset when none was given)."""
        return self._episode_seed

    @property
    def observes_state(self) -> bool:
        """Whether observations hold the privileged ``state`` (``"state"``, ``"rgb+state"``)."""
        return self.obs_mode in STATE_OBS_MODES

    @property
    def elapsed_steps(self) -> int:
        return self._elapsed

    def get_sim_state(self) -> np.ndarray:
        """The simulator state as a flat float64 vector (for exact replay of demos)."""
        return np.asarray(self._sim_get_state(), dtype=np.float64).ravel()

    def set_sim_state(self, state: np.ndarray) -> None:
        """Restore a state from :meth:`get_sim_state` (the episode must have been reset)."""
        self._sim_set_state(np.asarray(state, dtype=np.float64))

    def observe(self) -> dict[str, np.ndarray]:
        """The observation of the current simulator state (e.g. after :meth:`set_sim_state`)."""
        return self._observe()

    def evaluate(self) -> dict[str, bool]:
        """The stage flags of the current simulator state."""
        return self._flags()

    def stage_progress(self) -> float | None:
        """How near the current state is to the next stage, by the task's own geometry: minus
        the distance that the next stage's condition thresholds (e.g. gripper to block before
        the grasp, block to goal while carrying); ``0.0`` at success; ``None`` where the task
        defines none. A reference for measuring learned rewards, never a reward itself.

        Example:
            >>> import gymnasium as gym, stagegym
            >>> env = gym.make("StageGym/ToyPickPlace-v0", obs_mode="state")
            >>> _ = env.reset(seed=0)
            >>> env.unwrapped.stage_progress() < 0
            True
        """
        stage = stage_reward(self._flags(), self.stage_names)
        if stage >= self.num_stages:
            return 0.0
        value = self._sim_stage_progress(stage)
        return None if value is None else float(value)

    # ----------------------------------------------------------------- internals
    # reset() and step() are written from the pieces below so that a batched adapter
    # (ManiSkill's GPU simulation) can reuse them on arrays of envs.
    def _begin_episode(self, seed: int | None, options: dict[str, Any] | None) -> None:
        """The part of ``reset`` before the first evaluation: seed, simulator reset, clock."""
        super().reset(seed=seed)
        if not self._time_limit_checked:
            self._time_limit_checked = True
            self._check_time_limit()
        # Every episode gets an explicit seed (drawn from the env's generator when none is
        # given) so that demos can record it and replay the episode exactly.
        if seed is None:
            seed = int(self.np_random.integers(0, 2**31 - 1))
        self._episode_seed = int(seed)
        self._sim_reset(self._episode_seed, options or {})
        self._elapsed = 0
        self._needs_reset = False

    def _check_time_limit(self) -> None:
        """Refuse a Gymnasium ``TimeLimit`` longer than the task's horizon.

        ``gym.make(id, max_episode_steps=N)`` wraps the env in ``TimeLimit(N)``, which the env
        cannot see; it truncates by itself at its horizon, so an ``N`` above the horizon would
        be silently cut short. A shorter limit is honoured by the wrapper. The wrapper is
        looked for among the callers of the first ``reset`` (``TimeLimit.reset`` calls it,
        through the checker wrappers)."""
        frame = sys._getframe(1)
        for _ in range(32):
            if frame is None:
                return
            owner = frame.f_locals.get("self")
            if isinstance(owner, gym.wrappers.TimeLimit) and owner.unwrapped is self:
                limit = getattr(owner, "_max_episode_steps", None)
                if isinstance(limit, int) and limit > self.horizon:
                    raise ValueError(
                        f"{self.task.id}: max_episode_steps={limit} is more than the task's "
                        f"horizon of {self.horizon} steps, where its episodes end (the env "
                        f"truncates there itself): pass max_episode_steps={self.horizon} or "
                        "less (a shorter limit is honoured)"
                    )
                return
            frame = frame.f_back

    def _advance(self, action: Any) -> None:
        """The part of ``step`` before the evaluation: the checked action, action repeat, clock."""
        if self._needs_reset:
            raise RuntimeError(f"{self.task.id}: call reset() before step()")
        action = self._check_action(action)
        for _ in range(self.action_repeat):
            self._sim_step(action)
        self._elapsed += 1

    def _select_reward(self, stage: Any, success: Any, dense: Callable[[], Any]) -> Any:
        """The reward of ``reward_mode`` (``dense`` is called only in the dense mode)."""
        if self.reward_mode == "stages":
            return stage
        if self.reward_mode == "success":
            return success
        return dense()

    def _check_action(self, action: Any) -> np.ndarray:
        try:
            arr = np.asarray(action, dtype=np.float32)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"{self.task.id}: action must be numeric, got {action!r}") from exc
        expected = self.action_space.shape
        if arr.shape != expected:
            raise ValueError(f"{self.task.id}: action has shape {arr.shape}, expected {expected}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{self.task.id}: action contains NaN or inf: {arr}")
        return np.clip(arr, -1.0, 1.0)

    def _flags(self) -> dict[str, bool]:
        raw = self._sim_evaluate()
        missing = [name for name in self.stage_names if name not in raw]
        if missing:  # an adapter bug, not a user error
            raise KeyError(f"{self.task.id}: adapter did not evaluate stage flags {missing}")
        return {name: bool(raw[name]) for name in self.stage_names}

    def _observe(self) -> dict[str, np.ndarray]:
        return self._assemble_obs(
            self._sim_render_cameras, self._sim_proprio, self._sim_goal, self._sim_privileged_state
        )

    def _assemble_obs(
        self,
        images: Callable[[], Mapping[str, np.ndarray]],
        proprio: Callable[[], np.ndarray],
        goal: Callable[[], np.ndarray],
        state: Callable[[], np.ndarray],
    ) -> dict[str, np.ndarray]:
        """The observation dict from its sources; each is called only if the dict holds it."""
        obs: dict[str, np.ndarray] = {}
        if self.cameras:
            rendered = images()
            for cam in self.cameras:
                obs[f"rgb_{cam}"] = np.ascontiguousarray(rendered[cam], dtype=np.uint8)
        obs["proprio"] = np.asarray(proprio(), dtype=np.float32)
        if self.has_goal:
            obs["goal"] = np.asarray(goal(), dtype=np.float32)
        if self.observes_state:
            obs["state"] = np.asarray(state(), dtype=np.float32)
        return obs

    def _info(self, flags: dict[str, bool], stage: int) -> dict[str, Any]:
        return {
            "stage": int(stage),
            "success": bool(flags["success"]),
            "is_success": bool(flags["success"]),  # the key SB3's Monitor/EvalCallback read
            "max_stage": int(self._max_stage),
            "stage_flags": dict(flags),
            "seed": self._episode_seed,
        }

    # ----------------------------------------------------------------- adapter hooks
    def _sim_prepare(self) -> None:
        """Set the process up for the simulator before it is first imported (MuJoCo reads
        ``MUJOCO_GL`` then); the resolved ``obs_mode``, ``cameras`` etc. are set."""

    def _sim_build(self) -> None:
        """Create the simulator (called once from ``__init__``; cameras etc. are set)."""
        raise NotImplementedError

    def _sim_reset(self, seed: int, options: dict[str, Any]) -> None:
        """Reset the simulator deterministically from ``seed``."""
        raise NotImplementedError

    def _sim_step(self, action: np.ndarray) -> None:
        """Advance one control step (the base class applies the action repeat)."""
        raise NotImplementedError

    def _sim_evaluate(self) -> Mapping[str, bool]:
        """Raw stage flags: one entry per ``stage_names`` (``success`` included)."""
        raise NotImplementedError

    def _sim_render_cameras(self) -> Mapping[str, np.ndarray]:
        """Upright uint8 HWC images of ``self.cameras`` at ``self.image_size``."""
        raise NotImplementedError

    def _sim_render_front(self) -> np.ndarray:
        """A front view for ``render()``."""
        raise NotImplementedError

    def _sim_proprio(self) -> np.ndarray:
        raise NotImplementedError

    def _sim_proprio_dim(self) -> int:
        raise NotImplementedError

    def _sim_goal(self) -> np.ndarray:
        raise NotImplementedError

    def _sim_goal_dim(self) -> int:
        raise NotImplementedError

    def _sim_privileged_state(self) -> np.ndarray:
        raise NotImplementedError

    def _sim_state_dim(self) -> int:
        raise NotImplementedError

    def _sim_dense_reward(self) -> float:
        raise NotImplementedError

    def _sim_stage_progress(self, stage: int) -> float | None:
        """Minus the distance the condition of stage ``stage + 1`` thresholds, for the current
        state at ``stage < N`` (:meth:`stage_progress`); ``None``: not defined here."""
        return None

    def _sim_get_state(self) -> np.ndarray:
        raise NotImplementedError

    def _sim_set_state(self, state: np.ndarray) -> None:
        raise NotImplementedError


def _accepted_keywords(cls: type) -> list[str]:
    """The keywords ``cls(...)`` accepts, base classes' first: an adapter's ``__init__`` names
    only its own keywords and passes the rest on with ``**kwargs``."""
    per_class = []
    for klass in cls.__mro__:
        if "__init__" not in vars(klass):
            continue
        params = inspect.signature(vars(klass)["__init__"]).parameters.values()
        per_class.append(
            [
                p.name
                for p in params
                if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD) and p.name != "self"
            ]
        )
        if not any(p.kind is p.VAR_KEYWORD for p in params):
            break
    return [name for names in reversed(per_class) for name in names]


def _vector_box(dim: int) -> spaces.Box:
    return spaces.Box(-np.inf, np.inf, (int(dim),), np.float32)
