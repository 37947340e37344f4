"""A ``torch.utils.data.Dataset`` of demo slices, for training loops of one's own.

:class:`SliceDataset` (also ``DemoDataset.torch_dataset(horizon)``) holds every slice of
``horizon`` steps of a demo file, one item per valid start position, in file order: item ``i``
is always the same slice, so shuffling, splitting and seeding are the ``DataLoader``'s (or the
sampler's) business. An item is a dict of tensors in the vocabulary of
:meth:`DemoDataset.sample <stagegym.demos.DemoDataset.sample>` without the batch dimension,
so a ``DataLoader`` batch has the layout of ``sample()``.

Worker processes (``num_workers > 0``) each open the file themselves: a forked worker drops
the HDF5 handles it inherits, and a spawned one receives the dataset pickled without them.

This module imports torch; ``import stagegym.demos`` does not import it.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from stagegym.extras import missing_extra

try:
    import torch
except ImportError as exc:  # not in the core install
    raise missing_extra("torch", "torch", "DemoDataset.torch_dataset()", exc) from exc
from torch.utils.data import Dataset

__all__ = ["SliceDataset", "SliceSource"]


class SliceSource(Protocol):
    """What :class:`SliceDataset` reads slices from: a :class:`~stagegym.demos.DemoDataset`."""

    path: Path

    @property
    def lengths(self) -> np.ndarray: ...

    def slices(
        self,
        episodes: Sequence[int],
        starts: Sequence[int],
        horizon: int,
        *,
        keys: Sequence[str] | None = None,
        channels_first: bool = False,
    ) -> dict[str, Any]: ...


class SliceDataset(Dataset[dict[str, torch.Tensor]]):
    """Every slice of ``horizon`` steps of ``demos``, as a map-style torch ``Dataset``.

    ``len(ds)`` is the number of slice start positions, ``sum(max(T_e - horizon + 1, 0))``
    over the episodes' lengths ``T_e``; ``ds[i]`` is a dict of tensors: one per observation
    key, ``(horizon + 1, ...)`` in the file's dtype (images uint8, ``(3, H, W)`` per frame
    with ``channels_first``), ``actions`` ``(horizon, A)``, ``rewards`` and ``stage_labels``
    ``(horizon,)`` float32, and ``episodes``/``starts`` (int64 scalars: where the slice came
    from). Items are ordered by episode, then start. ``keys`` limits the observation keys
    (``[]`` for none, as a compact file needs).

    Example:
        >>> from torch.utils.data import DataLoader
        >>> from stagegym.demos import load
        >>> slices = load("StageGym/ToyPickPlace-v0").torch_dataset(horizon=3)
        >>> len(slices), slices[0]["actions"].shape, slices[0]["rgb_top"].dtype
        (980, torch.Size([3, 3]), torch.uint8)
        >>> batch = next(iter(DataLoader(slices, batch_size=8, shuffle=True)))
        >>> batch["rgb_top"].shape, batch["rewards"].shape
        (torch.Size([8, 4, 64, 64, 3]), torch.Size([8, 3]))
    """

    def __init__(
        self,
        demos: SliceSource,
        horizon: int,
        *,
        keys: Sequence[str] | None = None,
        channels_first: bool = False,
    ) -> None:
        if horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon}")
        self.demos = demos
        self.horizon = int(horizon)
        self.keys = None if keys is None else list(keys)
        self.channels_first = channels_first
        self._starts_per_episode = np.maximum(demos.lengths - self.horizon + 1, 0)
        self._bounds = np.cumsum(self._starts_per_episode)
        if len(self) == 0:
            longest = int(demos.lengths.max(initial=0))
            raise ValueError(
                f"{demos.path}: no episode has {self.horizon} steps (longest: {longest})"
            )
        # check the keys now, not in the first worker that reads an item
        demos.slices([self.position(0)[0]], [self.position(0)[1]], 1, keys=self.keys)

    def __len__(self) -> int:
        return int(self._bounds[-1]) if len(self._bounds) else 0

    def __repr__(self) -> str:
        return f"SliceDataset({self.demos!r}, horizon={self.horizon}, slices={len(self)})"

    def position(self, index: int) -> tuple[int, int]:
        """The episode and start step of item ``index`` (negative counts from the end)."""
        if not -len(self) <= index < len(self):
            raise IndexError(f"slice {index} out of range: {len(self)} slices")
        index %= len(self)
        episode = int(np.searchsorted(self._bounds, index, side="right"))
        start = index - int(self._bounds[episode] - self._starts_per_episode[episode])
        return episode, start

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        episode, start = self.position(int(index))
        batch = self.demos.slices(
            [episode], [start], self.horizon, keys=self.keys, channels_first=self.channels_first
        )
        return {k: torch.from_numpy(np.asarray(v[0])) for k, v in batch.items()}
