"""``stagegym rollout``: run a policy (scripted expert or random) on a task and write a video.

Each video frame puts the task's cameras side by side with the stage reward drawn as a bar
underneath, so a person can watch the stages being reached.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from stagegym.core import is_image_key
from stagegym.specs import get_spec

__all__ = ["add_parser", "compose_frame", "rollout"]


def compose_frame(obs: dict[str, np.ndarray], stage: int, num_stages: int) -> np.ndarray:
    """Cameras side by side (same height) over a stage bar: green up to ``stage`` of N."""
    images = [obs[k] for k in sorted(obs) if is_image_key(k)]
    height = max(img.shape[0] for img in images)
    row = np.concatenate(
        [np.pad(img, ((0, height - img.shape[0]), (0, 0), (0, 0))) for img in images], axis=1
    )
    bar = np.full((max(6, height // 16), row.shape[1], 3), 40, np.uint8)
    filled = round(row.shape[1] * stage / max(num_stages, 1))
    bar[:, :filled] = (60, 200, 90)
    return np.concatenate([row, bar], axis=0)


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
    """Run ``episodes`` episodes; returns one summary dict per episode and writes an mp4 if
    ``out`` is given. ``policy`` is ``"expert"`` (the task's scripted expert) or ``"random"``."""
    from tqdm.auto import tqdm

    spec = get_spec(task)
    kwargs: dict[str, Any] = {} if image_size is None else {"image_size": image_size}
    expert = None
    if policy == "expert":
        from stagegym.experts import get_expert

        expert = get_expert(spec.id)
        kwargs = {**expert.env_kwargs, **kwargs}
        kwargs.pop("cameras", None)  # the video needs the cameras
    elif policy != "random":
        raise ValueError(f"policy must be 'expert' or 'random', got {policy!r}")
    env = gym.make(spec.id, **kwargs)
    env.action_space.seed(seed)
    frames: list[np.ndarray] = []
    summaries = []
    bar = tqdm(total=episodes * spec.horizon, desc=f"{spec.name} ({policy})", disable=not progress)
    for episode in range(episodes):
        obs, info = env.reset(seed=seed + episode)
        if expert is not None:
            expert.reset(env.unwrapped)
        frames.append(compose_frame(obs, info["stage"], spec.num_stages))
        stages = [info["stage"]]
        done = False
        while not done:
            action = expert.act(env.unwrapped, obs) if expert else env.action_space.sample()
            obs, _, terminated, truncated, info = env.step(action)
            frames.append(compose_frame(obs, info["stage"], spec.num_stages))
            stages.append(info["stage"])
            done = terminated or truncated
            bar.update(1)
        summaries.append(
            {
                "episode": episode,
                "seed": seed + episode,
                "success": info["success"],
                "max_stage": info["max_stage"],
                "stages": stages,
            }
        )
    bar.close()
    env.close()
    if out is not None:
        import imageio.v2 as imageio

        out = Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_name(out.stem + ".partial" + out.suffix)
        imageio.mimwrite(tmp, frames, fps=20, macro_block_size=1)
        tmp.replace(out)
    return summaries


def _cmd_rollout(args: argparse.Namespace) -> int:
    summaries = rollout(
        args.task,
        policy=args.policy,
        episodes=args.episodes,
        seed=args.seed,
        out=args.out,
        image_size=args.image_size,
    )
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
    p = subparsers.add_parser("rollout", help="run an expert or random policy and write a video")
    p.add_argument("task", help="task id or name")
    p.add_argument("--policy", choices=("expert", "random"), default="expert")
    p.add_argument("--episodes", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--image-size", type=int, default=None)
    p.add_argument("--out", default=None, help="mp4 path")
    p.set_defaults(func=_cmd_rollout)
