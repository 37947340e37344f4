"""The data side of the learned reward: sample buffers, demo loading and batch mixing.

- :class:`SampleBuffer`: a ring buffer of (observation, stage, discriminator target) samples.
- :func:`load_demos`: demo episodes from a DemoDataset, a file, a task id or an iterable,
  refused early (:func:`check_demo_header`) when they were recorded on another task.
- :func:`demo_split` and :func:`concat_batches`: a batch drawn ``demo_ratio`` from demos and
  the rest from online data, as the learner and the DEMO3 agent's trainer both draw them.

Example:
    >>> demo_split(256, 0.5, demo_size=10, online_size=0)  # no online data yet: all demos
    (256, 0)
    >>> concat_batches([{"x": np.zeros(2)}, {"x": np.ones(1)}])["x"]
    array([0., 0., 1.])
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from stagegym.extras import missing_extra

try:
    import torch
except ImportError as exc:  # not in the core install
    raise missing_extra("torch", "reward", __name__, exc) from exc

__all__ = [
    "SampleBuffer",
    "check_demo_header",
    "concat_batches",
    "demo_split",
    "episode_field",
    "load_demos",
    "sample_balanced",
]

Batch = tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]


class SampleBuffer:
    """Ring buffer of (observation, stage, discriminator target) samples, numpy on the host.

    The target of a sample is its discriminator's training target in ``[0, 1]``
    (:func:`~stagegym.reward.stages.stage_targets`). Each sample also knows whether the next
    slot holds its episode's next sample (:meth:`take` with ``successors=True``), for
    bootstrapped targets.

    ``np.zeros`` maps pages lazily, so a large capacity costs memory only once it fills; when
    full, the oldest samples are overwritten.

    Args:
        layout: observation key -> (shape, dtype) of one sample.
        capacity: the most samples it holds.

    Example:
        >>> buffer = SampleBuffer({"state": ((2,), np.dtype(np.float32))}, capacity=3)
        >>> buffer.add({"state": np.arange(8, dtype=np.float32).reshape(4, 2)},
        ...            stage=np.array([0, 0, 1, 1]), target=np.array([0.5, 1, 0.5, 1]))
        >>> buffer.size, buffer.obs["state"][:, 0].tolist()  # the newest 3 of 4
        (3, [2.0, 4.0, 6.0])
        >>> obs, stage, target = buffer.sample(np.random.default_rng(0), 5)
        >>> obs["state"].shape, stage.shape
        ((5, 2), (5,))
        >>> *_, (next_obs, next_stage, continues) = buffer.take(np.array([0, 1, 2]), True)
        >>> next_stage.tolist(), continues.tolist()  # the episode's last row has no next one
        ([1, 1, 0], [True, True, False])
    """

    def __init__(self, layout: Mapping[str, tuple[tuple[int, ...], np.dtype]], capacity: int):
        self.capacity = int(capacity)
        self.obs = {
            k: np.zeros((self.capacity, *shape), dtype) for k, (shape, dtype) in layout.items()
        }
        self.stage = np.zeros(self.capacity, np.int16)
        self.target = np.zeros(self.capacity, np.float32)
        self.continues = np.zeros(self.capacity, bool)
        self.size = 0
        self._next = 0

    def add(
        self,
        obs: Mapping[str, np.ndarray],
        stage: np.ndarray,
        target: np.ndarray,
        continues: np.ndarray | None = None,
    ) -> None:
        """Store a batch of samples (one row per entry of ``stage``), overwriting the oldest.
        ``continues[i]``: row ``i + 1`` is the next sample of row ``i``'s episode (default:
        the batch is one episode in order, so every row but the last)."""
        n = len(stage)
        if continues is None:
            continues = np.arange(n) < n - 1
        if n > self.capacity:  # keep the newest
            obs = {k: v[-self.capacity :] for k, v in obs.items()}
            stage, target = stage[-self.capacity :], target[-self.capacity :]
            continues, n = continues[-self.capacity :], self.capacity
        idx = (self._next + np.arange(n)) % self.capacity
        for k, arr in self.obs.items():
            arr[idx] = obs[k]
        self.stage[idx] = stage
        self.target[idx] = target
        self.continues[idx] = continues
        self._next = int((self._next + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)

    def sample(self, rng: np.random.Generator, n: int, successors: bool = False) -> Any:
        """``n`` samples drawn uniformly with replacement: (observations, stages, targets),
        and their successors with ``successors`` (:meth:`take`)."""
        idx = np.sort(rng.integers(0, self.size, n))  # sorted: friendlier memory access
        return self.take(idx, successors)

    def class_indices(self, stage: int) -> tuple[np.ndarray, np.ndarray]:
        """The stored samples of ``stage``: those with a positive target, and the others."""
        at = self.stage[: self.size] == stage
        positive = self.target[: self.size] > 0
        return np.flatnonzero(at & positive), np.flatnonzero(at & ~positive)

    def take(self, idx: np.ndarray, successors: bool = False) -> Any:
        """The samples at ``idx``: (observations, stages, targets); with ``successors``, a
        fourth item ``(next observations, next stages, continues)``: each sample's next one
        in its episode, meaningful where ``continues``."""
        batch = {k: v[idx] for k, v in self.obs.items()}, self.stage[idx], self.target[idx]
        if not successors:
            return batch
        after = (idx + 1) % self.capacity
        # a slot that was never written holds zeros and is never marked as continued into
        following = ({k: v[after] for k, v in self.obs.items()}, self.stage[after],
                     self.continues[idx] & (after < self.size))  # fmt: skip
        return (*batch, following)

    def grown(self, capacity: int) -> SampleBuffer:
        """A copy with room for ``capacity`` samples, holding the same ones."""
        new = SampleBuffer({k: (v.shape[1:], v.dtype) for k, v in self.obs.items()}, capacity)
        n = self.size
        if n:
            new.add({k: v[:n] for k, v in self.obs.items()}, self.stage[:n], self.target[:n],
                    self.continues[:n])  # fmt: skip
        return new

    def state(self) -> dict[str, Any]:
        """The stored samples as tensors, for a checkpoint (:meth:`load_state`)."""
        n = self.size
        return {
            "obs": {k: torch.from_numpy(v[:n].copy()) for k, v in self.obs.items()},
            "stage": torch.from_numpy(self.stage[:n].copy()),
            "target": torch.from_numpy(self.target[:n].copy()),
            "continues": torch.from_numpy(self.continues[:n].copy()),
            "next": self._next,
        }

    def load_state(self, state: Mapping[str, Any]) -> None:
        """Replace the content with a :meth:`state`."""
        self.size, self._next = 0, 0
        stage = state["stage"].numpy()
        if len(stage):
            continues = state.get("continues")  # absent from older checkpoints: no links
            self.add(
                {k: v.numpy() for k, v in state["obs"].items()},
                stage,
                state["target"].numpy(),
                np.zeros(len(stage), bool) if continues is None else continues.numpy(),
            )
            self._next = int(state["next"]) % self.capacity


def sample_balanced(
    buffers: Sequence[SampleBuffer], shares: Sequence[float], per_class: int, num_stages: int,
    rng: np.random.Generator, successors: bool = False,
) -> Any:  # fmt: skip
    """Stage- and class-balanced samples: for each stage ``k < num_stages``, ``per_class``
    samples with a positive target and ``per_class`` without, drawn with replacement from
    ``buffers`` in the proportions ``shares`` (a buffer without a class gives its share to
    the others; a class no buffer has is left out). ``None`` when nothing is stored. With
    ``successors``, each sample's successor too (:meth:`SampleBuffer.take`).

    Example:
        >>> buf = SampleBuffer({"x": ((1,), np.dtype(np.float32))}, capacity=10)
        >>> buf.add({"x": np.zeros((4, 1), np.float32)}, np.array([0, 0, 1, 2]),
        ...         np.array([0.5, 0.0, 1.0, 0.0]))
        >>> _, stage, target = sample_balanced([buf], [1.0], 2, 2, np.random.default_rng(0))
        >>> stage.tolist(), target.tolist()
        ([0, 0, 0, 0, 1, 1], [0.5, 0.5, 0.0, 0.0, 1.0, 1.0])
    """
    parts = []
    for k in range(num_stages):
        pools = [buffer.class_indices(k) if buffer is not None else None for buffer in buffers]
        for c in (0, 1):
            have = [(b, p[c], w) for b, p, w in zip(buffers, pools, shares, strict=True)
                    if p is not None and len(p[c])]  # fmt: skip
            if not have:
                continue
            weights = np.array([w for *_, w in have], np.float64)
            weights = weights / weights.sum() if weights.sum() > 0 else None
            counts = rng.multinomial(per_class, weights if weights is not None else
                                     np.full(len(have), 1 / len(have)))  # fmt: skip
            for (buffer, idx, _), n in zip(have, counts, strict=True):
                if n:
                    parts.append(buffer.take(np.sort(rng.choice(idx, n)), successors))
    return concat_batches(parts) if parts else None


def demo_split(
    batch_size: int, demo_ratio: float, demo_size: int, online_size: int
) -> tuple[int, int]:
    """How many rows of a batch to draw from the demos and from the online data.

    ``round(batch_size * demo_ratio)`` demo rows and the rest online when both hold samples;
    everything from the one that does otherwise (``(0, 0)`` when neither does).

    Example:
        >>> demo_split(256, 0.25, demo_size=10, online_size=10)
        (64, 192)
    """
    if demo_size == 0:
        return 0, batch_size if online_size else 0
    if online_size == 0:
        return batch_size, 0
    n_demo = round(batch_size * demo_ratio)
    return n_demo, batch_size - n_demo


def concat_batches(parts: Sequence[Any]) -> Any:
    """Concatenate batches row-wise: arrays directly, mappings key by key and tuples item by
    item (nested as deep as they go); every part has the structure of the first."""
    first = parts[0]
    if isinstance(first, Mapping):
        return {k: concat_batches([p[k] for p in parts]) for k in first}
    if isinstance(first, tuple):
        return tuple(concat_batches([p[i] for p in parts]) for i in range(len(first)))
    return np.concatenate(parts)


def episode_field(episode: Any, *names: str) -> Any:
    """The first of ``names`` that a demo episode (an object or a mapping) has."""
    for name in names:
        if isinstance(episode, Mapping) and name in episode:
            return episode[name]
        if hasattr(episode, name):
            return getattr(episode, name)
    raise TypeError(
        f"a demo episode needs one of the fields {names}; got {type(episode).__name__} "
        "(expected a stagegym.demos episode or a mapping with 'observations' and 'rewards')"
    )


def load_demos(
    demos: Any, match: Mapping[str, Any] | None = None, num_stages: int | None = None
) -> Iterable[Any]:
    """Episodes from a DemoDataset, a path, a task id or an iterable of episodes.

    ``match`` holds the env's ``image_size``/``cameras``/``obs_mode`` and, from the wrappers,
    its ``env_id``. A task id, or a compact file (states, no observations), is rendered with
    those settings so that the observations fit the env; a file that stores observations is
    read as it is. A file or dataset recorded on another task, or with another stage count
    than ``num_stages``, is refused with :class:`~stagegym.demos.DemoMismatchError` before
    any observation is read, and a file or task with no episodes with a ``ValueError`` naming
    it (not the render cache's copy).
    """
    if demos is None:
        return []
    match = dict(match or {})
    env_id = match.pop("env_id", None)
    if isinstance(demos, str | os.PathLike):
        try:
            from stagegym import demos as demo_io
        except ImportError as exc:
            raise ImportError(
                f"demos={str(demos)!r} needs stagegym.demos to read it ({exc}); pass the "
                "episodes themselves instead"
            ) from exc
        if Path(demos).exists() or Path(demos).suffix in (".hdf5", ".h5"):
            header = demo_io.load(demos, render=False)
            check_demo_header(header, env_id, num_stages)
            if not len(header):  # before a render, whose cached copy errors would name
                header.close()
                raise ValueError(f"{demos}: holds no episodes, no demonstrations to learn from")
            if not header.compact:  # stored observations are used as they are
                return header
            header.close()  # a compact file is rendered like the env
            return demo_io.load(demos, **match)
        from stagegym.specs import get_spec

        # the bare name: the loader reads an id with a "/" as a path
        dataset = demo_io.load(get_spec(str(demos)).name, **match)
        check_demo_header(dataset, env_id, num_stages)
        if not len(dataset):
            raise ValueError(f"the shipped demos of {demos} hold no episodes")
        return dataset
    if isinstance(demos, Mapping):
        raise TypeError(
            "demos= takes a DemoDataset, a path, a task id or an iterable of episodes, "
            "not a single mapping (wrap one episode in a list)"
        )
    if not isinstance(demos, Iterable):
        raise TypeError(
            f"demos= takes a DemoDataset, a path, a task id or an iterable of episodes; got "
            f"{type(demos).__name__}"
        )
    check_demo_header(demos, env_id, num_stages)
    return demos


def check_demo_header(dataset: Any, env_id: str | None, num_stages: int | None) -> None:
    """Refuse demos whose header names another task or stage count (a DemoDataset has both;
    plain iterables of episodes have neither and are checked episode by episode later)."""
    file_id, file_stages = getattr(dataset, "env_id", None), getattr(dataset, "num_stages", None)
    where = getattr(dataset, "path", "the demos")
    problems = []
    if env_id is not None and file_id is not None and file_id != env_id:
        problems.append(f"they were recorded on {file_id!r}, the env is {env_id!r}")
    if num_stages is not None and file_stages is not None and int(file_stages) != num_stages:
        problems.append(f"they have {file_stages} stages, the env {num_stages}")
    if problems:
        from stagegym.demos import DemoMismatchError

        raise DemoMismatchError(
            f"{where}: these demos do not fit the env: "
            + "; ".join(problems)
            + " (pass the demos of the env's task, e.g. its task id)"
        )
