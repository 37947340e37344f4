"""Videos of episodes: the frame every StageGym video shows, and the one mp4 writer.

A frame (:func:`compose_frame`) puts the task's cameras side by side over a stage bar, so a
person can watch the stages being reached; :func:`write_mp4` writes frames as an H.264 mp4
atomically (through :mod:`stagegym.atomic`: a reader never sees half a video). ``stagegym
rollout``, evaluation videos and ``stagegym demos video`` all use these two.

Example:
    >>> import os, tempfile
    >>> import numpy as np
    >>> obs = {"rgb_front": np.zeros((64, 64, 3), np.uint8), "proprio": np.zeros(3)}
    >>> frame = compose_frame(obs, stage=1, num_stages=2)
    >>> frame.shape  # the camera over a 6-pixel bar, half of it green
    (70, 64, 3)
    >>> out = write_mp4(os.path.join(tempfile.mkdtemp(), "clip.mp4"), [frame] * 4)
    >>> out.stat().st_size > 0
    True
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from stagegym.atomic import atomic_path
from stagegym.core import is_image_key

__all__ = ["check_fps", "compose_frame", "write_mp4"]

_BAR_EMPTY = 40
_BAR_FILLED = (60, 200, 90)


def compose_frame(obs: Mapping[str, np.ndarray], stage: int, num_stages: int) -> np.ndarray:
    """The ``rgb_*`` images of ``obs`` side by side (padded to the same height) over a stage
    bar filled green up to ``stage`` of ``num_stages``; uint8 HxWx3."""
    images = [obs[k] for k in sorted(obs) if is_image_key(k)]
    if not images:
        raise ValueError("compose_frame: the observation has no camera images (rgb_* keys)")
    height = max(img.shape[0] for img in images)
    row = np.concatenate(
        [np.pad(img, ((0, height - img.shape[0]), (0, 0), (0, 0))) for img in images], axis=1
    )
    bar = np.full((max(6, height // 16), row.shape[1], 3), _BAR_EMPTY, np.uint8)
    filled = round(row.shape[1] * stage / max(num_stages, 1))
    bar[:, :filled] = _BAR_FILLED
    return np.concatenate([row, bar], axis=0)


def check_fps(fps: Any, where: str = "video") -> float:
    """``fps`` if it is a frame rate (a number above 0), else a ``ValueError`` naming
    ``where``: ffmpeg fails on a negative rate with a traceback of its own and writes a
    rate of 0 as 16 fps.

    Example:
        >>> check_fps(0, "demo.mp4")
        Traceback (most recent call last):
        ...
        ValueError: demo.mp4: fps must be a number above 0 (frames per second), got 0
    """
    if isinstance(fps, bool) or not isinstance(fps, int | float) or not fps > 0:
        raise ValueError(f"{where}: fps must be a number above 0 (frames per second), got {fps!r}")
    return fps


def write_mp4(
    path: str | os.PathLike[str],
    frames: Iterable[np.ndarray],
    *,
    fps: int = 20,
    quality: float = 5,
) -> Path:
    """Write ``frames`` (uint8 HxWx3, all the same size; any iterable, consumed as it is
    written) to ``path`` as an H.264 mp4 (yuv420p, ``quality`` 0-10 as in imageio), atomically:
    parent folders are made, and on an error nothing is left at ``path``. Returns ``path``."""
    import imageio_ffmpeg

    path = Path(path)
    check_fps(fps, f"write_mp4({path})")
    frames = iter(frames)
    first = next(frames, None)
    if first is None:
        raise ValueError(f"write_mp4({path}): no frames")
    height, width = first.shape[:2]
    with atomic_path(path) as tmp:
        # imageio picks a writer from the file name; the temporary name ends in .partial, so
        # imageio-ffmpeg (what imageio's FFMPEG writer runs) is called with the container set
        writer = imageio_ffmpeg.write_frames(
            str(tmp),
            (width, height),
            fps=fps,
            codec="libx264",
            quality=quality,
            pix_fmt_out="yuv420p",
            macro_block_size=1,
            output_params=["-f", "mp4"],
        )
        writer.send(None)
        try:
            writer.send(np.ascontiguousarray(first, np.uint8))
            for frame in frames:
                if frame.shape[:2] != (height, width):
                    raise ValueError(
                        f"write_mp4({path}): frame of size {frame.shape[:2]}, "
                        f"the first was {(height, width)}"
                    )
                writer.send(np.ascontiguousarray(frame, np.uint8))
        finally:
            writer.close()
    return path
