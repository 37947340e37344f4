"""The reward-quality figures of :mod:`stagegym.reward.quality` on episodes that ran on the
stage reward: ranked against the task's own progress, not a dense reward they do not have."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from stagegym.episodes import run_episode
from stagegym.experts import get_expert
from stagegym.reward.quality import HeldoutEpisode, policy_rollouts, reward_quality

TOY = "StageGym/ToyPickPlace-v0"


def test_an_episode_on_the_stage_reward_is_ranked_against_the_task_progress() -> None:
    env = gym.make(TOY, obs_mode="state", cameras=())
    result = run_episode(env, get_expert(TOY), seed=1, observations=True, progress=True)
    episode = HeldoutEpisode.from_result(result)
    assert episode.dense is None and episode.success
    assert episode.stage.shape == episode.progress.shape == (result.length,)
    with pytest.raises(ValueError, match="no dense to rank"):
        reward_quality([episode.progress], [episode], num_stages=2)
    more = [run_episode(env, get_expert(TOY), seed=s, observations=True, progress=True)
            for s in (2, 3)]  # fmt: skip
    episodes = [episode, *map(HeldoutEpisode.from_result, more)]  # the carry is short
    exact = reward_quality([e.progress for e in episodes], episodes, 2, reference="progress")
    assert [row["pooled_rho"] for row in exact["stages"]] == pytest.approx([1.0, 1.0])
    # the same episode on the dense reward: the same states and progress, the dense reward too
    dense_env = gym.make(TOY, obs_mode="state", cameras=(), reward_mode="dense")
    on_dense = policy_rollouts(dense_env, get_expert(TOY), episodes=1, seed=1)[0]
    assert np.array_equal(on_dense.progress, episode.progress)
    assert np.array_equal(on_dense.obs["state"], episode.obs["state"])
    assert on_dense.dense.shape == episode.stage.shape
    with pytest.raises(ValueError, match="reference must be"):
        reward_quality([episode.progress], [episode], num_stages=2, reference="stage")


def test_a_result_without_observations_is_refused() -> None:
    env = gym.make(TOY, obs_mode="state", cameras=())
    with pytest.raises(ValueError, match="needs a result with observations"):
        HeldoutEpisode.from_result(run_episode(env, None, seed=0))
