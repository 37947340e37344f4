"""Helpers for the demo tests: record toy-task episodes with the expert or random actions."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym

import stagegym  # noqa: F401 - registers the ids
from stagegym.demos import RecordDemos
from stagegym.experts import get_expert

TOY = "StageGym/ToyPickPlace-v0"


def record(path: Path, seeds, *, policy: str = "expert", **kwargs) -> Path:
    """Record one episode per seed on the toy task with the expert or random actions."""
    make_kwargs = kwargs.pop("make_kwargs", {})
    env = RecordDemos(gym.make(TOY, **make_kwargs), path, source=policy, **kwargs)
    expert = get_expert(TOY)
    try:
        for seed in seeds:
            obs, _ = env.reset(seed=seed)
            expert.reset(env.unwrapped)
            env.action_space.seed(seed)
            done = False
            while not done:
                if policy == "expert":
                    action = expert.act(env.unwrapped, obs)
                else:
                    action = env.action_space.sample()
                obs, _, terminated, truncated, _ = env.step(action)
                done = terminated or truncated
    finally:
        env.close()
    return path
