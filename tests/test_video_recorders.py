"""The standard video recorders work on StageGym envs: Gymnasium's ``RecordVideo`` and
SB3's ``VecVideoRecorder`` (both need moviepy, from the ``video`` extra)."""

from __future__ import annotations

import gymnasium as gym
import imageio.v2 as imageio
import numpy as np
import pytest

import stagegym  # noqa: F401  (registers the ids)

TOY = "StageGym/ToyPickPlace-v0"


def _frames(path) -> np.ndarray:
    return np.stack(imageio.mimread(path, memtest=False))


def test_gymnasium_record_video_writes_every_episode(tmp_path) -> None:
    pytest.importorskip("moviepy", reason="pip install 'stagegym[video]'")
    env = gym.wrappers.RecordVideo(
        gym.make(TOY, render_mode="rgb_array"),
        video_folder=str(tmp_path / "videos"),
        episode_trigger=lambda episode: True,
        disable_logger=True,
    )
    for seed in (0, 1):  # each reset closes the previous episode's video
        env.reset(seed=seed)
        for _ in range(20):
            env.step(env.action_space.sample())
    env.close()
    videos = sorted((tmp_path / "videos").glob("*.mp4"))
    assert len(videos) == 2, videos
    frames = _frames(videos[0])
    assert frames.shape[0] == 21 and frames.shape[-1] == 3 and frames.std() > 5


def test_sb3_vec_video_recorder_writes_a_clip(tmp_path) -> None:
    pytest.importorskip("moviepy", reason="pip install 'stagegym[video]'")
    vec_env = pytest.importorskip("stable_baselines3.common.vec_env")
    envs = vec_env.DummyVecEnv([lambda: gym.make(TOY, render_mode="rgb_array")] * 2)
    envs = vec_env.VecVideoRecorder(
        envs,
        str(tmp_path),
        record_video_trigger=lambda step: step == 0,
        video_length=15,
        name_prefix="toy",
    )
    envs.seed(0)
    envs.reset()
    for _ in range(20):
        envs.step(np.stack([envs.action_space.sample() for _ in range(2)]))
    envs.close()
    videos = sorted(tmp_path.glob("toy*.mp4"))
    assert len(videos) == 1, videos
    assert _frames(videos[0]).shape[0] >= 15
