"""The one episode loop (``stagegym.episodes``) and its definition of success."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import stagegym  # noqa: F401  (registers the ids)
from stagegym.episodes import EpisodeResult, run_episode, run_episodes_side_by_side
from stagegym.experts import get_expert

TOY = "StageGym/ToyPickPlace-v0"


class FickleExpert:
    """The toy expert until the block is on the goal, then it carries the block away: the
    episode reaches success and loses it."""

    def __init__(self) -> None:
        self.expert = get_expert(TOY)

    def reset(self, env) -> None:
        self.expert.reset(env)
        self.placed = False

    def act(self, env, obs):
        self.placed = self.placed or env._sim_evaluate()["success"]
        if self.placed:
            away = -np.sign(env._goal)
            return np.array([away[0], away[1], 1.0], np.float32)
        return self.expert.act(env, obs)


def _env(**kwargs) -> gym.Env:
    return gym.make(TOY, **{"obs_mode": "state", "cameras": (), **kwargs})


def test_expert_episode() -> None:
    result = run_episode(_env(), get_expert(TOY), seed=3)
    assert isinstance(result, EpisodeResult) and result.seed == 3
    assert result.success and result.max_stage == 2 == max(result.stages)
    assert result.length == 100 == len(result.rewards) == len(result.stages) - 1
    assert result.episode_return == sum(result.stages[1:])  # stage rewards
    assert result.frames is None and result.observations is None


def test_success_is_the_last_step() -> None:
    result = run_episode(_env(), FickleExpert(), seed=3)
    assert result.max_stage == 2 and result.stages[-1] < 2  # reached, then lost
    assert not result.success


def test_terminate_on_success_ends_at_the_success_step() -> None:
    result = run_episode(_env(terminate_on_success=True), get_expert(TOY), seed=3)
    assert result.success and result.length < 100 and result.stages[-1] == 2


def test_callable_and_random_policies() -> None:
    env = _env()
    zero = run_episode(env, lambda obs: np.zeros(3, np.float32), seed=0)
    assert zero.stages == [0] * 101 and not zero.success
    env.action_space.seed(7)
    first = run_episode(env, None, seed=1)
    env.action_space.seed(7)
    assert run_episode(env, None, seed=1) == first  # random actions from the seeded space


def test_frames_observations_and_on_step() -> None:
    seen = []
    env = gym.make(TOY)
    result = run_episode(
        env,
        get_expert(TOY),
        seed=0,
        frames=True,
        observations=True,
        on_step=lambda obs, reward, info: seen.append((reward, info["stage"])),
    )
    assert seen == list(zip(result.rewards, result.stages[1:], strict=True))
    assert len(result.frames) == len(result.observations) == result.length + 1
    assert result.frames[0].shape == (70, 128, 3)  # two 64 px cameras over the stage bar
    first, _ = env.reset(seed=0)
    assert all(np.array_equal(first[k], result.observations[0][k]) for k in first)
    assert run_episode(_env(), None, seed=0, frames=True).frames == []  # no cameras


def test_side_by_side_episodes_are_the_one_by_one_episodes() -> None:
    """Two envs, five seeds, episodes of different lengths (ending at success): each
    episode is the one :func:`run_episode` gives its seed (its observations and progress
    too), an env whose episode ends starts the next seed, and only the first episode keeps
    frames."""
    envs = [gym.make(TOY, terminate_on_success=True) for _ in range(2)]
    experts = [get_expert(TOY) for _ in envs]
    steps_seen = []

    def experts_side_by_side(obs, t):  # each env's expert, restarted with its episode
        steps_seen.append(t.tolist())
        actions = np.zeros((len(envs), 3), np.float32)
        for j, (env, expert) in enumerate(zip(envs, experts, strict=True)):
            if t[j] == 0:
                expert.reset(env.unwrapped)
            if t[j] >= 0:
                actions[j] = expert.act(env.unwrapped, {k: v[j] for k, v in obs.items()})
        return actions

    seeds = [3, 4, 5, 6, 7]
    results = run_episodes_side_by_side(envs, experts_side_by_side, seeds, frames=True,
                                        observations=True, progress=True)  # fmt: skip
    single_env = gym.make(TOY, terminate_on_success=True)
    alone = [run_episode(single_env, get_expert(TOY), seed=s, observations=True, progress=True)
             for s in seeds]  # fmt: skip
    assert [r.seed for r in results] == seeds
    for together, single in zip(results, alone, strict=True):
        assert (together.success, together.max_stage, together.stages, together.rewards) == (
            single.success, single.max_stage, single.stages, single.rewards
        )  # fmt: skip
        assert together.progress == single.progress and len(single.progress) == single.length
        assert all(
            np.array_equal(a[k], b[k])
            for a, b in zip(together.observations, single.observations, strict=True)
            for k in a
        )
    assert results[-1].progress[-1] == 0.0  # at success
    assert len({r.length for r in results}) > 1  # the envs ran out of step
    assert len(results[0].frames) == results[0].length + 1
    assert all(r.frames is None for r in results[1:])
    assert steps_seen[0] == [0, 0] and steps_seen[-1].count(-1) == 1  # one env done first
    assert sum(row.count(0) for row in steps_seen) == len(seeds)
