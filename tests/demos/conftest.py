"""Shared fixtures: toy-task demo files recorded once per test session."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import pytest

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


@pytest.fixture(scope="session")
def toy_file(tmp_path_factory) -> Path:
    """Three expert episodes with images (64 px, both cameras) and states."""
    return record(tmp_path_factory.mktemp("demos") / "toy.hdf5", [0, 1, 2])


@pytest.fixture(scope="session")
def toy_compact(tmp_path_factory) -> Path:
    """Two expert episodes recorded compact (state obs, no cameras)."""
    return record(
        tmp_path_factory.mktemp("demos") / "compact.hdf5",
        [5, 6],
        make_kwargs={"obs_mode": "state", "cameras": ()},
    )


@pytest.fixture(autouse=True)
def _private_cache(tmp_path, monkeypatch):
    # rendered files must never land in the user's real cache during tests
    monkeypatch.setenv("STAGEGYM_CACHE", str(tmp_path / "cache"))
