"""``stagegym rollout``: run a policy (scripted expert or random) on a task and write a video.

Each video frame puts the task's cameras side by side with the stage reward drawn as a bar
underneath (:func:`stagegym.video.compose_frame`), so a person can watch the stages being
reached. The episodes run through :func:`stagegym.episodes.run_episode`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from stagegym.core import with_task_cameras
from stagegym.episodes import run_episode
from stagegym.specs import get_spec
from stagegym.video import write_mp4

__all__ = [
    "add_parser",
    "rollout",
]


def rollout(
    task: str,
    *,
    policy: str = "expert",
    episodes: int = 1,
    seed: int = 0,
    out: str | Path | None = None,
    image_size: int | None = None,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """Run ``episodes`` episodes; returns one summary dict per episode (``episode``, ``seed``,
    ``success`` and ``max_stage`` as :class:`~stagegym.episodes.EpisodeResult` defines them,
    ``stages``) and writes an mp4 if ``out`` is given. ``policy`` is ``"expert"`` (the task's
    scripted expert) or ``"random"``."""
    from tqdm.auto import tqdm

    spec = get_spec(task)
    kwargs: dict[str, Any] = {} if image_size is None else {"image_size": image_size}
    expert = None
    if policy == "expert":
        from stagegym.experts import get_expert

        expert = get_expert(spec.id)
        kwargs = with_task_cameras({**expert.env_kwargs, **kwargs})  # the video needs them
    elif policy != "random":
        raise ValueError(f"policy must be 'expert' or 'random', got {policy!r}")
    env = gym.make(spec.id, **kwargs)
    env.action_space.seed(seed)
    frames: list[np.ndarray] = []
    summaries = []
    bar = tqdm(total=episodes * spec.horizon, desc=f"{spec.name} ({policy})", disable=not progress)
    for episode in range(episodes):
        result = run_episode(
            env,
            expert,
            seed=seed + episode,
            frames=out is not None,
            on_step=lambda *_: bar.update(1),
        )
        frames.extend(result.frames or [])
        summaries.append(
            {
                "episode": episode,
                "seed": result.seed,
                "success": result.success,
                "max_stage": result.max_stage,
                "stages": result.stages,
            }
        )
    bar.close()
    env.close()
    if out is not None:
        write_mp4(out, frames)
    return summaries


#: flags of ``stagegym rollout`` passed on to :func:`rollout` as they are
_FORWARDED_FLAGS = ("policy", "episodes", "seed", "out", "image_size")


def _cmd_rollout(args: argparse.Namespace) -> int:
    summaries = rollout(args.task, **{name: getattr(args, name) for name in _FORWARDED_FLAGS})
    for s in summaries:
        first = {k: s["stages"].index(k) for k in sorted(set(s["stages"]))}
        print(
            f"episode {s['episode']} seed {s['seed']}: success={s['success']} "
            f"max_stage={s['max_stage']} first step at each stage={json.dumps(first)}"
        )
    if args.out:
        print(f"video: {args.out}")
    return 0


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Attach ``stagegym rollout`` to the main CLI."""
    p = subparsers.add_parser("rollout", help="run an expert or random policy and write a video")
    p.add_argument("task", help="task id or name")
    p.add_argument("--policy", choices=("expert", "random"), default="expert")
    p.add_argument("--episodes", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--image-size", type=int, default=None)
    p.add_argument("--out", default=None, help="mp4 path")
    p.set_defaults(func=_cmd_rollout)
