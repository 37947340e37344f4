"""``RecordDemos``: a Gymnasium wrapper that records any policy's episodes into a demo file."""

from __future__ import annotations

import functools
import os
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from stagegym.demos.episode import Episode
from stagegym.demos.format import UNKNOWN_SEED, check_seed
from stagegym.demos.writer import DemoWriter
from stagegym.runlock import RunLock, file_lock

__all__ = ["RecordDemos"]


class RecordDemos(gym.Wrapper):
    """Record every finished episode (observations, actions, rewards, terminations,
    truncations and, for StageGym envs, simulator states) into the demo file at ``path``.

    An episode is finished when ``terminated`` or ``truncated``; an episode cut short by
    ``reset()`` is dropped, so every recorded episode is one the env itself ended. The seed
    comes from ``env.unwrapped.episode_seed`` (StageGym envs draw one when ``reset`` gets
    none), the states from ``env.unwrapped.get_sim_state()``.

    Writes are atomic: episodes go to a temporary file beside ``path``, which replaces
    ``path`` after every ``commit_every`` finished episodes (default 1: every episode) and at
    :meth:`close`, so a crash or ``SIGKILL`` loses no finished episode and never leaves a
    half-written ``path``. ``mode="a"`` (default) keeps the episodes already in ``path``;
    ``mode="w"`` replaces them. An episode whose write fails (e.g. a full disk) is rolled
    back alone and the error raised from :meth:`step`; the earlier ones stay.

    Each commit copies the file so far into the next temporary file, so its cost grows with
    the file: on ``ToyPickPlace`` with images (42 kB per episode, an episode of 100 steps
    takes ~0.4 s to record), 50 episodes committed one by one cost 12-23 ms more per episode
    than one commit at close (``benchmarks/bench_demos.py``, 2 busy cores), 3-6 %; the copy
    costs ~1.7 ms per MB of file. For files of hundreds of MB pass ``commit_every=k`` (or
    None: only at :meth:`close`); the temporary file is flushed after every episode, and the
    next writer of ``path`` recovers what a killed one held
    (:func:`~stagegym.demos.writer.recover_partials`).

    Args:
        env: the env to record; wrap the env ``gym.make`` returned (not one whose observations
            another wrapper changed) so that the file can be replayed from its id and kwargs.
        path: the demo file (``.hdf5``).
        successful_only: keep only episodes that reached success.
        record_states: store ``states`` (needs ``env.unwrapped.get_sim_state``).
        source: who made the episodes (the file's ``source`` attribute).
        env_kwargs: the ``gym.make`` kwargs to store; default ``env.spec.kwargs``.
        commit_every: move the file into place after every this many kept episodes (1:
            each; None: only at :meth:`close`).
        record_observations: False writes a compact file (actions, rewards, states; no
            observations), re-rendered on load by :mod:`~stagegym.demos.replay`.

    Example:
        >>> import os, tempfile, gymnasium as gym, stagegym
        >>> from stagegym.demos import RecordDemos, load
        >>> path = os.path.join(tempfile.mkdtemp(), "toy.hdf5")
        >>> env = RecordDemos(gym.make("StageGym/ToyPickPlace-v0"), path, source="random")
        >>> for seed in (0, 1):
        ...     _ = env.reset(seed=seed)
        ...     done = False
        ...     while not done:
        ...         _, _, term, trunc, _ = env.step(env.action_space.sample())
        ...         done = term or trunc
        >>> env.close()
        >>> ds = load(path)
        >>> len(ds), ds[0].seed, ds[0].observations["rgb_top"].shape
        (2, 0, (101, 64, 64, 3))
    """

    def __init__(
        self,
        env: gym.Env,
        path: str | os.PathLike[str],
        *,
        successful_only: bool = False,
        record_states: bool = True,
        source: str = "unknown",
        env_kwargs: dict[str, Any] | None = None,
        mode: str = "a",
        commit_every: int | None = 1,
        record_observations: bool = True,
    ) -> None:
        super().__init__(env)
        if not isinstance(env.observation_space, gym.spaces.Dict):
            raise TypeError(
                f"RecordDemos needs a Dict observation space, got {env.observation_space}"
            )
        base = env.unwrapped
        env_id = (
            env.spec.id
            if env.spec is not None
            else getattr(getattr(base, "task", None), "id", None)
        )
        if env_id is None:
            raise ValueError("RecordDemos: the env has no spec id; make it with gym.make")
        if env_kwargs is None:
            env_kwargs = dict(env.spec.kwargs) if env.spec is not None else {}
        self.successful_only = bool(successful_only)
        self.record_states = bool(record_states) and hasattr(base, "get_sim_state")
        self.record_observations = bool(record_observations)
        if not self.record_observations and not self.record_states:
            raise ValueError(
                "RecordDemos: record_observations=False needs simulator states to replay "
                "(record_states=True and an env with get_sim_state)"
            )
        self.commit_every = commit_every
        self.path = Path(path)
        self._open_writer = functools.partial(
            DemoWriter.for_env,
            self.path,
            env,
            env_id=env_id,
            env_kwargs=env_kwargs,
            source=source,
            store_observations=self.record_observations,
            lock=False,
        )
        # held from here to close(): the writers it opens one after another are one writer
        self._lock: RunLock | None = file_lock(self.path).acquire()
        try:
            self._writer: DemoWriter | None = self._open_writer(mode=mode)
        except BaseException:
            self._release_lock()
            raise
        self._buffer: dict[str, Any] | None = None
        self._since_commit = 0
        self.episodes_seen = 0
        self.episodes_kept = 0

    # ------------------------------------------------------------------ gym API
    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        """Reset the env and start recording an episode; a seed that a demo file cannot store
        (outside ``0 .. 2**63 - 1``) is refused here, before the episode is played."""
        where = f"RecordDemos({self.path}).reset"
        if kwargs.get("seed") is not None:
            check_seed(kwargs["seed"], where)
        obs, info = self.env.reset(**kwargs)
        seed = getattr(self.env.unwrapped, "episode_seed", None)
        if seed is None:
            seed = kwargs.get("seed")
        self._buffer = {
            "seed": UNKNOWN_SEED if seed is None else check_seed(seed, where),
            "obs": [_copy(obs)] if self.record_observations else None,
            "actions": [],
            "rewards": [],
            "terminations": [],
            "truncations": [],
            "states": [self._state()] if self.record_states else None,
            "success": bool(info.get("success", False)),
            "max_stage": int(info.get("max_stage", info.get("stage", 0))),
            "final_success": bool(info.get("success", False)),
        }
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        buf = self._buffer
        if buf is not None:
            if buf["obs"] is not None:
                buf["obs"].append(_copy(obs))
            buf["actions"].append(np.asarray(action, np.float32).copy())
            buf["rewards"].append(float(reward))
            buf["terminations"].append(bool(terminated))
            buf["truncations"].append(bool(truncated))
            if buf["states"] is not None:
                buf["states"].append(self._state())
            buf["success"] = buf["success"] or bool(info.get("success", False))
            buf["final_success"] = bool(info.get("success", False))
            buf["max_stage"] = max(buf["max_stage"], int(info.get("max_stage", 0)))
            if terminated or truncated:
                self._finish_episode()
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        """Move the file into place and close the env."""
        try:
            if self._writer is not None:
                self._writer.commit()
                self._writer = None
        finally:
            self._release_lock()
            super().close()

    def _release_lock(self) -> None:
        lock = getattr(self, "_lock", None)
        if lock is not None:
            lock.release()
            self._lock = None

    # ------------------------------------------------------------------ internals
    def _state(self) -> np.ndarray:
        return np.asarray(self.env.unwrapped.get_sim_state(), np.float64).copy()

    def _finish_episode(self) -> None:
        buf, self._buffer = self._buffer, None
        assert buf is not None
        self.episodes_seen += 1
        if self.successful_only and not buf["success"]:
            return
        if self._writer is None:
            raise RuntimeError(f"RecordDemos({self.path}): the recorder is closed")
        observations = {}
        if buf["obs"] is not None:
            observations = {k: np.stack([o[k] for o in buf["obs"]]) for k in buf["obs"][0]}
        episode = Episode(
            observations=observations,
            actions=np.stack(buf["actions"]),
            rewards=np.asarray(buf["rewards"], np.float32),
            terminations=np.asarray(buf["terminations"], bool),
            truncations=np.asarray(buf["truncations"], bool),
            seed=buf["seed"],
            success=buf["success"],
            max_stage=buf["max_stage"],
            states=None if buf["states"] is None else np.stack(buf["states"]),
            attrs={"final_success": buf["final_success"]},
        )
        self._writer.add_episode(episode)
        self.episodes_kept += 1
        self._since_commit += 1
        if self.commit_every and self._since_commit >= self.commit_every:
            writer, self._writer = self._writer, None
            writer.commit()
            self._since_commit = 0
            # the next writer starts from a copy of the committed file (see the cost above)
            self._writer = self._open_writer(mode="a")

    def __del__(self) -> None:
        # An unclosed recorder (e.g. after an exception) must not leave its temporary file.
        writer = getattr(self, "_writer", None)
        if writer is not None and not writer.closed and getattr(self, "_since_commit", 0):
            import warnings

            warnings.warn(
                f"RecordDemos({self.path}) was garbage-collected without close(): the "
                "episodes since the last commit were discarded",
                RuntimeWarning,
                stacklevel=1,
            )
        if writer is not None and not writer.closed:
            writer.abort()
        self._release_lock()


def _copy(obs: dict[str, Any]) -> dict[str, np.ndarray]:
    return {k: np.array(v, copy=True) for k, v in obs.items()}
