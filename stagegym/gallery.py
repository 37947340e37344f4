"""The task gallery: one picture per task, a strip of frames from its shipped demos, one at
the start and one where each stage is first reached, captioned with the step and the stage.

``stagegym gallery --out docs/gallery`` draws every registered task whose simulator is
installed and says, one line each, why it skipped the others; the README shows the
pictures. A strip replays one episode of the task's compact demo file at one camera
(:func:`~stagegym.demos.replay.replay_episode`), so it costs one episode, not a whole
rendered file.

Example:
    >>> strip = task_strip("ToyPickPlace", size=48)
    >>> strip.size  # three 48 px frames (start, block_grasped, success) and their captions
    ... # (block_grasped in two lines at this size), under a title wider than they are
    (169, 123)
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stagegym.extras import require
from stagegym.specs import TASKS, get_spec

__all__ = ["GalleryEntry", "add_parser", "render_gallery", "stage_frames", "task_strip"]

_PAD = 4
_BACKGROUND = (255, 255, 255)
_TEXT = (30, 30, 30)
_MUTED = (110, 110, 110)


@dataclass(frozen=True)
class GalleryEntry:
    """What :func:`render_gallery` did for one task."""

    task: str
    """The task id."""
    path: Path | None
    """The picture written, or ``None`` when the task was skipped."""
    reason: str = ""
    """Why it was skipped."""


def stage_frames(
    task: str, *, camera: str | None = None, size: int = 96, episode: int = 0
) -> list[tuple[int, str, np.ndarray]]:
    """``(step, caption, image)`` at the start of episode ``episode`` of ``task``'s shipped
    demos and where each stage is first reached (stages reached at the same step share a
    frame, captioned ``a + b``), rendered at ``camera`` (default: the task's first) and
    ``size`` pixels.

    Example:
        >>> [(t > 0, caption) for t, caption, _ in stage_frames("ToyPickPlace", size=32)]
        [(False, 'start'), (True, 'block_grasped'), (True, 'success')]
    """
    import gymnasium as gym

    import stagegym  # noqa: F401 - registers the ids
    from stagegym.demos.loading import load
    from stagegym.demos.replay import replay_episode, replay_kwargs

    spec = get_spec(task)
    camera = camera or spec.cameras[0]
    with load(spec.id, render=False) as ds:
        recorded = ds[episode]
        kwargs = replay_kwargs(ds.env_kwargs, {"cameras": [camera], "image_size": size})
        env = gym.make(ds.env_id, **kwargs)
    try:
        result = replay_episode(env, recorded)
        stage_names = list(env.unwrapped.stage_names)
    finally:
        env.close()
    images = result.episode.observations[f"rgb_{camera}"]
    stages = [int(info["stage"]) for info in result.infos]
    frames = [(0, "start", images[0])]
    reached = stages[0]
    for t, stage in enumerate(stages):
        if stage > reached:
            names = " + ".join(stage_names[reached:stage])
            frames.append((t, names, images[t]))
            reached = stage
    return frames


def task_strip(task: str, *, camera: str | None = None, size: int = 96) -> Any:
    """The gallery picture of ``task``: :func:`stage_frames` side by side, each over its step
    and stage, under the task's name (a ``PIL.Image``)."""
    require("matplotlib", "reward", "stagegym gallery")  # Pillow and its font come with it
    from PIL import Image, ImageDraw

    spec = get_spec(task)
    camera = camera or spec.cameras[0]
    frames = stage_frames(task, camera=camera, size=size)
    title_font, font = _font(12), _font(10)
    line = _line_height(font)
    title_h = _line_height(title_font) + _PAD
    title = f"{spec.name}  ({camera} camera)"
    # stages reached at one step are listed one a line under their frame, a name too long
    # for the frame wrapped after an underscore
    measure = ImageDraw.Draw(Image.new("RGB", (1, 1)))
    captions = [
        [part for name in caption.split(" + ") for part in _wrap(measure, name, font, size)]
        for _, caption, _ in frames
    ]
    width = max(_PAD + len(frames) * (size + _PAD), 2 * _PAD + round(title_font.getlength(title)))
    height = _PAD + title_h + size + (1 + max(map(len, captions))) * line + _PAD
    canvas = Image.new("RGB", (width, height), _BACKGROUND)
    draw = ImageDraw.Draw(canvas)
    draw.text((_PAD, _PAD), title, fill=_TEXT, font=title_font)
    top = _PAD + title_h
    for i, ((t, _, image), names) in enumerate(zip(frames, captions, strict=True)):
        left = _PAD + i * (size + _PAD)
        canvas.paste(Image.fromarray(np.asarray(image, np.uint8)), (left, top))
        draw.text((left, top + size), f"t={t}", fill=_MUTED, font=font)
        for k, text in enumerate(names, start=1):
            draw.text((left, top + size + k * line), text, fill=_TEXT, font=font)
    return canvas


def render_gallery(
    out: str | os.PathLike[str],
    *,
    tasks: Sequence[str] | None = None,
    size: int = 96,
    log: Any = None,
) -> list[GalleryEntry]:
    """Write ``<out>/<Name>.png`` (:func:`task_strip`) for each of ``tasks`` (default: every
    registered task) whose simulator is installed and renders here; the others are skipped,
    with the reason. Each outcome is printed to ``log`` (default stdout) as it happens."""
    from stagegym.atomic import atomic_path
    from stagegym.errors import StageGymError

    log = log or sys.stdout
    out = Path(out)
    entries = []
    for spec in [get_spec(t) for t in tasks] if tasks else list(TASKS.values()):
        if not spec.is_installed():
            reason = f"{spec.simulator} is not installed (pip install 'stagegym[{spec.extra}]')"
            entries.append(GalleryEntry(spec.id, None, reason))
            print(f"skip {spec.id}: {reason}", file=log, flush=True)
            continue
        try:
            strip = task_strip(spec.id, size=size)
        # a simulator that cannot render on this machine (no Vulkan or EGL driver), or demos
        # that are not shipped: one task's problem, not the gallery's
        except (StageGymError, ImportError, RuntimeError, OSError) as exc:
            reason = f"{type(exc).__name__}: {exc}".splitlines()[0]
            entries.append(GalleryEntry(spec.id, None, reason))
            print(f"skip {spec.id}: {reason}", file=log, flush=True)
            continue
        path = out / f"{spec.name}.png"
        with atomic_path(path) as tmp:
            strip.save(tmp, format="PNG", optimize=True)
        entries.append(GalleryEntry(spec.id, path))
        print(f"wrote {path} ({path.stat().st_size / 1000:.0f} kB)", file=log, flush=True)
    return entries


def _font(size: int) -> Any:
    """matplotlib's DejaVu Sans at ``size`` px (what every install has); PIL's own font
    where that is missing."""
    from matplotlib import font_manager
    from PIL import ImageFont

    try:
        path = font_manager.findfont(font_manager.FontProperties(family="DejaVu Sans"))
        return ImageFont.truetype(path, size)
    except OSError:
        return ImageFont.load_default()


def _line_height(font: Any) -> int:
    return font.getbbox("Ag_t=0")[3] + 3


def _wrap(draw: Any, name: str, font: Any, width: int) -> list[str]:
    """``name`` in lines of at most ``width`` pixels, broken after underscores (a part that
    is still too long is shortened with an ellipsis).

    Example:
        >>> from PIL import Image, ImageDraw
        >>> draw = ImageDraw.Draw(Image.new("RGB", (1, 1)))
        >>> _wrap(draw, "cubeA_above_cubeB", _font(10), 96), _wrap(draw, "success", _font(10), 96)
        (['cubeA_above_', 'cubeB'], ['success'])
    """
    lines: list[str] = []
    for part in name.replace("_", "_\n").split("\n"):
        if lines and draw.textlength(lines[-1] + part, font=font) <= width:
            lines[-1] += part
        else:
            lines.append(part)
    return [_fit(draw, text, font, width) for text in lines if text]


def _fit(draw: Any, text: str, font: Any, width: int) -> str:
    """``text``, shortened with an ellipsis to ``width`` pixels."""
    if draw.textlength(text, font=font) <= width:
        return text
    while text and draw.textlength(text + "...", font=font) > width:
        text = text[:-1]
    return text + "..."


def _cmd_gallery(args: argparse.Namespace) -> int:
    entries = render_gallery(args.out, tasks=args.tasks, size=args.size)
    drawn = sum(e.path is not None for e in entries)
    print(f"{drawn} of {len(entries)} tasks drawn into {args.out}")
    return 0 if drawn else 1


def add_parser(subparsers: Any) -> None:
    """Add ``stagegym gallery`` to the ``stagegym`` CLI."""
    p = subparsers.add_parser(
        "gallery", help="draw one picture per task: a demo's frames at each stage change"
    )
    p.add_argument("--out", default="docs/gallery", help="folder of the PNGs (<Name>.png)")
    p.add_argument("--tasks", nargs="+", default=None, help="task ids or names (default: all)")
    p.add_argument("--size", type=int, default=96, help="frame size in pixels")
    p.set_defaults(func=_cmd_gallery)
