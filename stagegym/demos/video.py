"""Videos of demonstrations: every camera side by side over a stage bar, one mp4 per call
(frames by :func:`stagegym.video.compose_frame`, written by :func:`stagegym.video.write_mp4`)."""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from stagegym.core import is_image_key
from stagegym.demos.episode import Episode
from stagegym.video import check_fps, compose_frame, write_mp4

__all__ = ["episode_frames", "write_video"]

_MIN_HEIGHT = 256  # small images (the toy task's 64 px) are upscaled to be watchable


def episode_frames(
    episode: Episode, num_stages: int, *, stage_bar: bool = True
) -> list[np.ndarray]:
    """One RGB frame per observation of ``episode`` (uint8 HxWx3, even sizes for H.264).

    The stage shown with observation ``t`` is the stage reward of the step that led to it.
    """
    keys = sorted(k for k in episode.observations if is_image_key(k))
    if not keys:
        raise ValueError("the episode has no camera images (render it first)")
    rewards = np.asarray(episode.rewards)
    stages = np.concatenate([[0], np.clip(rewards, 0, num_stages)]) if stage_bar else None
    frames = []
    for t in range(episode.num_samples + 1):
        obs = {k: episode.observations[k][t] for k in keys}
        frame = compose_frame(obs, int(stages[t]) if stages is not None else 0, num_stages)
        scale = max(1, -(-_MIN_HEIGHT // frame.shape[0]))
        frame = frame.repeat(scale, axis=0).repeat(scale, axis=1)
        pad = ((0, frame.shape[0] % 2), (0, frame.shape[1] % 2), (0, 0))
        frames.append(np.pad(frame, pad))
    return frames


def write_video(
    source: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    episodes: Sequence[int] | None = None,
    fps: int = 10,
    image_size: int | None = None,
) -> Path:
    """Write ``episodes`` (default: the first three) of a demo file or a task's shipped demos
    to ``out`` (mp4). Files without images are rendered first (and cached)."""
    from stagegym.atomic import check_output_file
    from stagegym.demos.loading import load

    check_output_file(out)  # before rendering and encoding, not after
    check_fps(fps, str(out))
    ds = load(source, image_size=image_size, progress=True)
    if not ds.has_images:
        ds = load(ds.path, render=True, image_size=image_size, progress=True)
    indices = list(range(min(3, len(ds)))) if episodes is None else list(episodes)
    stage_bar = ds.env_kwargs.get("reward_mode", "stages") == "stages"

    def frames() -> Iterator[np.ndarray]:
        for index in indices:
            shown = episode_frames(ds[index], ds.num_stages, stage_bar=stage_bar)
            yield from shown + [shown[-1]] * (fps // 2)  # hold the end for half a second

    return write_mp4(out, frames(), fps=fps, quality=8)
