"""Uniform draws over pools of items: the slice sampling that the demo dataset
(:meth:`stagegym.demos.DemoDataset.sample`) and DEMO3's replay
(:class:`demo3_agent.buffer.EpisodeBuffer`) share, and the class-balanced draws of DEMO3's
discriminator batches.

Both are pure functions of their sizes and a ``numpy`` generator, so a seeded generator gives
the same batch wherever the episodes are kept (in memory or in an HDF5 file).

Example:
    >>> import numpy as np
    >>> episodes, starts = sample_slices(np.array([5, 2, 4]), 6, 3, np.random.default_rng(0))
    >>> episodes.tolist(), starts.tolist()  # episode 1 (2 steps) holds no 3-step slice
    ([2, 2, 0, 0, 0, 0], [1, 0, 2, 1, 1, 0])
"""

from __future__ import annotations

import numpy as np

__all__ = ["draw_from_pools", "sample_slices"]


def draw_from_pools(
    sizes: np.ndarray, count: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """``count`` draws, with replacement, uniform over the items of all the pools together:
    for each draw the pool and the item's index in it. Empty pools are never drawn.

    Example:
        >>> pools, items = draw_from_pools(np.array([0, 3, 1]), 4, np.random.default_rng(1))
        >>> pools.tolist(), items.tolist()
        ([1, 1, 2, 2], [1, 2, 0, 0])
    """
    sizes = np.asarray(sizes)
    bounds = np.cumsum(sizes)
    flat = rng.integers(0, int(sizes.sum()), size=count)
    pools = np.searchsorted(bounds, flat, side="right")
    return pools, flat - (bounds[pools] - sizes[pools])


def sample_slices(
    lengths: np.ndarray, batch_size: int, horizon: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """``batch_size`` slices of ``horizon`` steps from episodes of ``lengths`` steps, uniform
    over all valid slices (a slice lies inside its episode): each slice's episode and start.

    Raises ``ValueError`` when no episode has ``horizon`` steps."""
    lengths = np.asarray(lengths)
    starts_per_episode = np.maximum(lengths - horizon + 1, 0)
    if int(starts_per_episode.sum()) == 0:
        raise ValueError(f"no episode has {horizon} steps (longest: {int(lengths.max(initial=0))})")
    return draw_from_pools(starts_per_episode, batch_size, rng)
