"""Replay: re-create an episode's observations from its seed, actions and simulator states, at
any image size or camera set, and check that its stage rewards reproduce.

Replay resets the env with the episode's seed (so the first observation *is* a fresh
``reset(seed)``) and steps the recorded actions. With ``states`` in the file
(``mode="states"``) it compares the simulator state after every step with the recorded one
and, where they drift apart (a simulator that is not bit-for-bit deterministic), restores
the recorded state before observing, so the observations always show the recorded episode.
``mode="actions"`` never restores: it tests that actions alone reproduce the episode.
The restore threshold (``state_atol``, max abs difference over the state vector) is loose on
purpose: restoring a state also resets what the vector does not hold (controller targets,
warm starts), which can disturb the next step more than a sub-centimetre drift would.

:func:`render_file` writes a whole file re-rendered; :func:`cached_render` does so once per
(source file, settings) into ``$STAGEGYM_CACHE/demos`` (default ``~/.cache/stagegym``), and
again when the cached file is found truncated.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from stagegym.atomic import check_output_file
from stagegym.demos.dataset import DemoDataset
from stagegym.demos.episode import Episode
from stagegym.demos.format import FORMAT_VERSION
from stagegym.demos.manifest import sha256_of
from stagegym.demos.writer import DemoWriter
from stagegym.errors import DemoError, DemoFormatError, DemoReplayError
from stagegym.runlock import RunLock

__all__ = [
    "ReplayResult",
    "cache_dir",
    "cached_render",
    "render_file",
    "render_settings",
    "replay_episode",
    "replay_in_file",
    "replay_kwargs",
    "stage_shift",
]


@dataclass
class ReplayResult:
    """What replaying one episode produced and how closely it matched the recording."""

    episode: Episode
    """The episode with the replayed observations (actions, states, seed as recorded)."""
    rewards: np.ndarray
    """The rewards the env gave while stepping the recorded actions."""
    reward_mismatches: int
    """Steps whose replayed reward differs from the recorded one."""
    resyncs: int
    """Steps after which the recorded state had to be restored (``mode="states"``)."""
    initial_state_error: float | None
    """Max abs difference between the reset state and the recorded first state."""
    max_state_error: float | None
    """Max abs state difference seen after a step, before any restore."""
    infos: list[dict[str, Any]] = field(default_factory=list)
    """The ``info`` of the reset and of every step (``T + 1``), as the env gave them."""

    @property
    def rewards_match(self) -> bool:
        return self.reward_mismatches == 0

    @property
    def stage_shift(self) -> float:
        """How many steps early or late the replay's stages came (:func:`stage_shift`: 0
        when the rewards match, ``inf`` when the two disagree beyond that). Drift under
        ``state_atol`` in a contact-rich scene can move a stage's first step by one, even
        with states restored."""
        return stage_shift(self.rewards, np.asarray(self.episode.rewards, np.float32))


def stage_shift(rewards: Any, recorded: Any, limit: int = 10) -> float:
    """The smallest ``k`` such that each step's reward in either sequence is one of the
    other's rewards of the ``k`` steps either side: 0 for an exact match, 1 where a stage
    came one step early or late, ``inf`` past ``limit`` (say, a stage one of them never
    shows near there).

    Example:
        >>> stage_shift([0, 0, 1, 1, 2], [0, 1, 1, 1, 2]), stage_shift([0, 1, 0], [0, 0, 0])
        (1.0, inf)
    """
    ours, theirs = np.asarray(rewards, np.float64), np.asarray(recorded, np.float64)
    if ours.shape != theirs.shape:
        raise ValueError(f"{ours.shape[0]} replayed rewards against {theirs.shape[0]} recorded")

    if np.allclose(ours, theirs):
        return 0.0

    def within(x: np.ndarray, y: np.ndarray, k: int) -> bool:
        windows = np.lib.stride_tricks.sliding_window_view(np.pad(y, k, mode="edge"), 2 * k + 1)
        return bool(np.all(np.any(np.abs(windows - x[:, None]) < 1e-6, axis=-1)))

    for k in range(min(limit, len(theirs)) + 1):
        if within(ours, theirs, k) and within(theirs, ours, k):
            return float(k)
    return float("inf")


def replay_episode(
    env: Any,
    episode: Episode,
    *,
    mode: str = "auto",
    state_atol: float = 1e-2,
) -> ReplayResult:
    """Replay ``episode`` in ``env`` (made with the file's env id; any image size/cameras).

    ``mode``: ``"states"`` (step the actions, restore recorded states where they drift),
    ``"actions"`` (open loop) or ``"auto"`` (``"states"`` when the episode has states).

    Example:
        >>> import gymnasium as gym, stagegym
        >>> from stagegym.demos import load
        >>> ds = load("ToyPickPlace", render=False)
        >>> env = gym.make(ds.env_id, image_size=32)
        >>> result = replay_episode(env, ds[0])
        >>> result.rewards_match, result.episode.observations["rgb_top"].shape[1:]
        (True, (32, 32, 3))
    """
    if mode == "auto":
        mode = "states" if episode.states is not None else "actions"
    if mode not in ("states", "actions"):
        raise ValueError(f"mode must be 'auto', 'states' or 'actions', got {mode!r}")
    if mode == "states" and episode.states is None:
        raise ValueError("mode='states' needs an episode recorded with states")
    base = env.unwrapped
    can_state = hasattr(base, "get_sim_state") and episode.states is not None
    obs, info = env.reset(seed=int(episode.seed))
    observations, infos = [obs], [info]
    initial_error = max_error = None
    resyncs = 0
    if can_state:
        initial_error = _state_error(base.get_sim_state(), episode.states[0])
        max_error = 0.0
        if mode == "states" and initial_error > state_atol:
            base.set_sim_state(episode.states[0])
            observations = [base.observe()]
            resyncs += 1
    rewards = np.zeros(episode.num_samples, np.float32)
    for t, action in enumerate(episode.actions):
        obs, reward, _, _, info = env.step(action)
        rewards[t] = reward
        infos.append(info)
        if can_state:
            recorded = episode.states[t + 1]
            error = _state_error(base.get_sim_state(), recorded)
            max_error = max(max_error, error)
            if mode == "states" and error > state_atol:
                base.set_sim_state(recorded)
                obs = base.observe()
                resyncs += 1
        observations.append(obs)
    keys = observations[0].keys()
    replayed = Episode(
        observations={k: np.stack([o[k] for o in observations]) for k in keys},
        actions=episode.actions,
        rewards=episode.rewards,
        terminations=episode.terminations,
        truncations=episode.truncations,
        seed=episode.seed,
        success=episode.success,
        max_stage=episode.max_stage,
        states=episode.states,
        index=episode.index,
        attrs=dict(episode.attrs),
    )
    mismatches = int(np.sum(~np.isclose(rewards, np.asarray(episode.rewards, np.float32))))
    return ReplayResult(replayed, rewards, mismatches, resyncs, initial_error, max_error, infos)


def _state_error(a: np.ndarray, b: np.ndarray) -> float:
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if a.shape != b.shape:
        raise DemoFormatError(
            f"recorded state has {b.shape[0]} values, the env's has {a.shape[0]} "
            "(recorded with another simulator version or task definition?)"
        )
    return float(np.max(np.abs(a - b), initial=0.0))


def replay_kwargs(recorded: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """The ``gym.make`` kwargs for re-rendering: the recorded ones updated by ``overrides``.

    A compact file (recorded with ``cameras=()``) gets the task's default cameras back, or
    the cameras ``overrides`` name, and ``obs_mode="rgb"`` unless ``overrides`` name another
    mode. ``obs_mode="state"`` in ``overrides`` drops the recorded cameras (that mode has
    none), and ``cameras=[]`` in ``overrides`` turns a recorded ``"rgb+state"`` into
    ``"state"``.

    Example:
        >>> replay_kwargs({"obs_mode": "state", "cameras": []}, {"image_size": 96})
        {'obs_mode': 'rgb', 'image_size': 96}
        >>> replay_kwargs({"obs_mode": "state", "cameras": []}, {"cameras": ["top"]})
        {'obs_mode': 'rgb', 'cameras': ['top']}
        >>> replay_kwargs({"obs_mode": "rgb", "cameras": ["top"]}, {"obs_mode": "state"})
        {'obs_mode': 'state'}
    """
    kwargs = dict(recorded)
    compact = list(kwargs.get("cameras", ["default"])) == []
    if "cameras" not in overrides:
        if compact:
            kwargs.pop("cameras")
            kwargs["obs_mode"] = "rgb"
        if overrides.get("obs_mode") == "state":
            kwargs.pop("cameras", None)
    elif compact and overrides["cameras"]:
        kwargs["obs_mode"] = "rgb"  # as with the default cameras; overrides may name another
    kwargs.update(overrides)
    if "cameras" in kwargs and kwargs["cameras"] is not None:
        kwargs["cameras"] = list(kwargs["cameras"])
        if not kwargs["cameras"] and kwargs.get("obs_mode") == "rgb+state":
            kwargs["obs_mode"] = "state"
    return kwargs


def render_file(
    source: str | os.PathLike[str] | DemoDataset,
    out: str | os.PathLike[str],
    overrides: Mapping[str, Any] | None = None,
    *,
    progress: bool = True,
    strict: bool = False,
) -> Path:
    """Write ``out``: every episode of ``source`` (a demo file, or a :class:`DemoDataset` of
    one, used as it is) replayed with kwargs updated by ``overrides`` (e.g.
    ``{"image_size": 96, "cameras": ["top"]}``). Recorded rewards are kept; replayed
    rewards that differ produce a warning (``strict=True``: an error). Each episode records
    ``replay_reward_mismatches`` and ``replay_resyncs`` (see :class:`ReplayResult`)."""
    import gymnasium as gym
    from tqdm.auto import tqdm

    import stagegym  # noqa: F401 - registers the ids

    check_output_file(out)  # before every episode is replayed, not after
    src = source if isinstance(source, DemoDataset) else DemoDataset(source)
    where = src.path
    kwargs = replay_kwargs(src.env_kwargs, overrides or {})
    env = gym.make(src.env_id, **kwargs)
    writer = DemoWriter.for_env(
        out,
        env,
        mode="w",
        env_id=src.env_id,
        env_kwargs=kwargs,
        source=src.source,
        extra_attrs={"rendered_from": where.name},
    )
    bad: list[str] = []
    try:
        for episode in tqdm(
            src, total=len(src), desc=f"render {where.name}", unit="episode", disable=not progress
        ):
            result = replay_in_file(env, episode, where)
            if not result.rewards_match:
                bad.append(f"demo_{episode.index} ({result.reward_mismatches} steps)")
            # provenance: how faithfully this episode was re-rendered
            result.episode.attrs["replay_reward_mismatches"] = result.reward_mismatches
            result.episode.attrs["replay_resyncs"] = result.resyncs
            writer.add_episode(result.episode)
        if bad and strict:
            raise DemoFormatError(f"{where}: replayed rewards differ in {', '.join(bad)}")
        path = writer.commit()
    except BaseException:
        writer.abort()
        raise
    finally:
        env.close()
        src.close()
    if bad:
        warnings.warn(
            f"{where}: replayed rewards differ from the recorded ones in {', '.join(bad)}; "
            "observations show the recorded states",
            RuntimeWarning,
            stacklevel=2,
        )
    return path


def replay_in_file(env: Any, episode: Episode, source: Any, mode: str = "auto") -> ReplayResult:
    """:func:`replay_episode` of an episode of the file ``source``, with errors that name the
    file and the episode: a :class:`~stagegym.demos.format.DemoError` keeps its class, any
    other error of the env becomes a :class:`~stagegym.demos.format.DemoReplayError`."""
    where = f"{source}: data/demo_{episode.index} (seed {episode.seed}): replay failed"
    try:
        return replay_episode(env, episode, mode=mode)
    except DemoError as exc:
        raise type(exc)(f"{where}: {exc}") from exc
    except Exception as exc:  # the env's own error (bad action, simulator failure)
        raise DemoReplayError(f"{where}: {type(exc).__name__}: {exc}") from exc


def cache_dir() -> Path:
    """``$STAGEGYM_CACHE`` or ``~/.cache/stagegym``."""
    return Path(os.environ.get("STAGEGYM_CACHE") or Path.home() / ".cache" / "stagegym")


def render_settings(
    source: str | os.PathLike[str] | DemoDataset, overrides: Mapping[str, Any]
) -> dict:
    """The ``gym.make`` kwargs that re-rendering ``source`` with ``overrides`` uses
    (:func:`replay_kwargs`), with the task's default ``obs_mode``, cameras and image size
    written out: two requests that render the same observations get the same settings, so
    :func:`cached_render` renders them once (``load(task)`` asks for ``obs_mode="rgb"``,
    ``load(path)`` of the same compact file for nothing, ``demos video`` for either).

    Example:
        >>> from stagegym.demos.manifest import shipped_path
        >>> path = shipped_path("ToyPickPlace")
        >>> render_settings(path, {}) == render_settings(path, {"obs_mode": "rgb"})
        True
        >>> render_settings(path, {"image_size": 32})["image_size"]
        32
    """
    from stagegym.specs import get_spec

    if isinstance(source, DemoDataset):  # already open: read its header, not the file again
        kwargs, spec = replay_kwargs(source.env_kwargs, overrides), get_spec(source.env_id)
    else:
        with DemoDataset(source) as src:
            kwargs, spec = replay_kwargs(src.env_kwargs, overrides), get_spec(src.env_id)
    kwargs.setdefault("obs_mode", "rgb")
    if kwargs["obs_mode"] != "state":  # camera settings matter only where images are drawn
        if kwargs.get("cameras") is None:
            kwargs["cameras"] = list(spec.cameras)
        kwargs.setdefault("image_size", spec.image_size)
    return kwargs


def cached_render(
    source: str | os.PathLike[str] | DemoDataset,
    overrides: Mapping[str, Any],
    *,
    progress: bool = True,
) -> Path:
    """The re-rendered version of ``source`` (a demo file, or a :class:`DemoDataset` of one,
    not opened again) for ``overrides``, rendered on first use into ``cache_dir()/demos`` and
    read from there afterwards; the cache key is the source's sha256 and
    :func:`render_settings`. ``progress``: while rendering, a line naming the cache file and a
    progress bar with an ETA, on stderr.

    The cache's writes are atomic, but a cached file can still be cut short afterwards (a
    copy or a sync of the cache folder that ran out of room, a disk error): one that HDF5
    cannot open is rendered again, with a ``RuntimeWarning`` naming it, instead of being
    returned (and refused by every later load) for good."""
    owned = not isinstance(source, DemoDataset)
    src = DemoDataset(source) if owned else source  # one open for the key and the render
    try:
        path, settings = src.path, render_settings(src, overrides)
        key = json.dumps(
            {"sha256": sha256_of(path), "settings": settings, "v": FORMAT_VERSION},
            sort_keys=True,
            default=list,
        )
        digest = hashlib.sha256(key.encode()).hexdigest()[:16]
        out = cache_dir() / "demos" / f"{path.stem}-{digest}.hdf5"
        problem = _unreadable(out) if out.exists() else None
        if problem is not None:
            warnings.warn(
                f"{out}: the cached rendering of {path} is truncated or unreadable ({problem}); "
                "rendering it again",
                RuntimeWarning,
                stacklevel=2,
            )
            out.unlink(missing_ok=True)
        if not out.exists():
            # processes that start together (a sweep's runs) render once: the others wait
            lock = RunLock(out.parent, f".{out.name}.render.lock")
            say = (lambda holder: _say_waiting(holder, out)) if progress else None
            lock.acquire(wait=True, on_wait=say)
            try:
                if not out.exists():
                    _render_into_cache(src, out, overrides, settings, progress)
            finally:
                lock.release()
    finally:
        if owned:
            src.close()
    return out


def _render_into_cache(
    src: DemoDataset, out: Path, overrides: Mapping[str, Any], settings: dict, progress: bool
) -> None:
    announce = progress and len(src) > 0  # an empty file renders at once
    if announce:
        what = ", ".join(f"{k}={v}" for k, v in sorted(settings.items()))
        print(
            f"stagegym: rendering {len(src)} episodes of {src.path.name} ({what}) once, "
            f"into the cache {out} (later loads read it; $STAGEGYM_CACHE moves it)",
            file=sys.stderr,
            flush=True,
        )
    render_file(src, out, overrides, progress=announce)


def _say_waiting(holder: Mapping[str, Any], out: Path) -> None:
    print(
        f"stagegym: waiting for pid {holder.get('pid', '?')}, which is rendering {out} "
        "into the cache",
        file=sys.stderr,
        flush=True,
    )


def _unreadable(path: Path) -> str | None:
    """Why HDF5 cannot open ``path`` (a truncated file: its end is short of the one its
    superblock records), or ``None``. Only the superblock and the root group are read."""
    import h5py

    try:
        with h5py.File(path, "r"):
            return None
    except OSError as exc:
        return str(exc)
