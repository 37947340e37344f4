"""Opening demonstrations: :func:`load` from a demo file path or a task id, rendering compact
files (states and actions, no images) on first use and caching the result.

Example:
    >>> ds = load("ToyPickPlace", render=False)
    >>> ds.compact, ds.env_id
    (True, 'StageGym/ToyPickPlace-v0')
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from stagegym.demos.dataset import DemoDataset
from stagegym.demos.manifest import shipped_path
from stagegym.demos.replay import cached_render
from stagegym.errors import DemoNotFoundError, UnknownTaskError
from stagegym.specs import get_spec

__all__ = ["load"]


def load(
    source: str | os.PathLike[str],
    *,
    image_size: int | None = None,
    cameras: Sequence[str] | None = None,
    obs_mode: str | None = None,
    render: bool | None = None,
    in_memory: bool = False,
    seed: int | None = None,
    progress: bool = True,
) -> DemoDataset:
    """Open demonstrations from a file path or a task id.

    A task id (``"StageGym/PickPlace-v0"`` or ``"PickPlace"``) loads the dataset shipped in
    ``stagegym/datasets/`` for that task, found through its ``manifest.json``. Shipped files are
    compact (states, actions and rewards, no images); their observations are rendered by
    :mod:`~stagegym.demos.replay` on first use, at the task's default cameras and image size
    unless ``image_size``/``cameras``/``obs_mode`` say otherwise, and cached in
    ``$STAGEGYM_CACHE`` (default ``~/.cache/stagegym``). ``render=False`` returns the compact
    file as it is. A path is rendered the same way when it is a compact file (no
    observations stored) or when ``image_size``, ``cameras`` or ``obs_mode`` are given (or
    ``render=True``); otherwise it is read as it is.

    ``seed`` seeds :meth:`DemoDataset.sample`'s generator. ``progress``: when observations
    are rendered (the first use of a file at given settings; later loads read the cache),
    a line naming the cache file and a progress bar with an ETA, on stderr;
    ``progress=False`` renders silently.

    Example:
        >>> from stagegym.demos import load
        >>> ds = load("ToyPickPlace", render=False)
        >>> len(ds) >= 10, ds.env_id, ds.compact, ds.has_states
        (True, 'StageGym/ToyPickPlace-v0', True, True)
    """
    overrides = {
        k: v
        for k, v in (("image_size", image_size), ("cameras", cameras), ("obs_mode", obs_mode))
        if v is not None
    }
    if not str(source).strip():
        # Path("") is "." (the working directory): say what was actually passed
        raise DemoNotFoundError(
            f"{str(source)!r}: empty path, expected a demo file (.hdf5) or a task id"
        )
    path = Path(source)
    if not path.exists():
        try:
            get_spec(str(source))
        except UnknownTaskError as exc:
            if path.suffix in (".hdf5", ".h5") or os.sep in str(source):
                raise DemoNotFoundError(f"{source}: no such demo file") from exc
            raise DemoNotFoundError(
                f"{source}: no such demo file, and not a task id ({exc})"
            ) from exc
        return _load_shipped(
            shipped_path(str(source)), overrides, render, in_memory, seed, progress
        )
    if render or overrides:
        return _rendered(path, overrides, in_memory, seed, progress)
    # Opened once: reading a file's header and episode table is what costs (seconds for
    # thousands of episodes), so the dataset that tells whether to render is the one returned
    # or the one rendered from.
    ds = DemoDataset(path, seed=seed)
    if render is None and ds.compact:
        return _rendered(ds, overrides, in_memory, seed, progress)
    return _in_memory(ds) if in_memory else ds


def _load_shipped(
    path: Path,
    overrides: dict[str, Any],
    render: bool | None,
    in_memory: bool,
    seed: int | None,
    progress: bool,
) -> DemoDataset:
    ds = DemoDataset(path, seed=seed)
    if render is not False and (not ds.has_images or overrides):
        return _rendered(ds, {"obs_mode": "rgb", **overrides}, in_memory, seed, progress)
    return _in_memory(ds) if in_memory else ds


def _rendered(
    source: Path | DemoDataset,
    overrides: dict[str, Any],
    in_memory: bool,
    seed: int | None,
    progress: bool,
) -> DemoDataset:
    try:
        path = cached_render(source, overrides, progress=progress)
    finally:
        if isinstance(source, DemoDataset):
            source.close()  # what was rendered from it is read from the cache
    return DemoDataset(path, in_memory=in_memory, seed=seed)


def _in_memory(ds: DemoDataset) -> DemoDataset:
    try:
        ds._read_images()
    except BaseException:
        ds.close()
        raise
    return ds
