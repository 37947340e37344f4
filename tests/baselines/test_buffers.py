"""DemoMixReplayBuffer: batch composition, demo rows, layouts, relabelling and pickling.

The demos are the toy task's shipped ones (state observations); the online rows are marked
with a reward of -1 (stage rewards are never negative), so each sampled row's origin shows.
"""

from __future__ import annotations

import pickle
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from gymnasium import spaces

from stagegym.baselines.buffers import DemoMixReplayBuffer
from stagegym.baselines.config import BaselineConfig
from stagegym.baselines.train import _learned_demo_reward, load_demos, make_env
from stagegym.wrappers import DiscriminatorRewardWrapper

CFG = BaselineConfig(task="ToyPickPlace", obs="state", num_demos=3)


@pytest.fixture(scope="module")
def demos():
    env = make_env(CFG)
    episodes = load_demos(CFG, env)
    env.close()
    return episodes


def _buffer(demos, ratio=0.25, online=0, capacity=500) -> DemoMixReplayBuffer:
    env = make_env(CFG)
    buffer = DemoMixReplayBuffer(
        capacity, env.observation_space, env.action_space, device="cpu", demo_ratio=ratio
    )
    if demos is not None:
        buffer.add_demos(demos)
    obs, _ = env.reset(seed=0)
    for t in range(online):
        action = env.action_space.sample()
        nxt, _, _, truncated, _ = env.step(action)
        batch = {k: v[None] for k, v in obs.items()}
        buffer.add(batch, {k: v[None] for k, v in nxt.items()}, action[None],
                   np.array([-1.0]), np.array([False]), [{}])  # fmt: skip
        obs = env.reset(seed=t)[0] if truncated else nxt
    env.close()
    return buffer


def _demo_transitions(demos) -> dict[bytes, tuple]:
    """(obs, action) -> (reward, next obs) of every demo transition."""
    table = {}
    for ep in demos:
        for t in range(len(ep.actions)):
            obs = np.concatenate([ep.observations[k][t] for k in ("proprio", "state")])
            key = np.concatenate([obs, ep.actions[t]]).astype(np.float32).tobytes()
            nxt = np.concatenate([ep.observations[k][t + 1] for k in ("proprio", "state")])
            table[key] = (float(ep.rewards[t]), nxt.astype(np.float32))
    return table


def test_batch_composition_and_demo_rows(demos):
    buffer = _buffer(demos, ratio=0.25, online=150)
    assert buffer.demo_size == sum(len(ep.actions) for ep in demos) and buffer.size() == 150
    table = _demo_transitions(demos)
    for batch_size, ratio in ((256, 0.25), (50, 0.5), (7, 0.3), (3, 0.9)):
        buffer.demo_ratio = ratio
        batch = buffer.sample(batch_size)
        n_demo = round(batch_size * ratio)
        rewards = batch.rewards.numpy().ravel()
        assert len(rewards) == batch_size and batch.actions.shape == (batch_size, 3)
        assert (rewards[:n_demo] >= 0).all() and (rewards[n_demo:] == -1).all()
        assert not batch.dones.any()  # truncation is not termination
        obs = np.concatenate([batch.observations[k] for k in ("proprio", "state")], axis=1)
        nxt = np.concatenate([batch.next_observations[k] for k in ("proprio", "state")], axis=1)
        for i in range(n_demo):
            key = np.concatenate([obs[i], batch.actions[i].numpy()]).tobytes()
            reward, next_obs = table[key]  # a demo transition, exactly
            assert rewards[i] == reward and np.array_equal(nxt[i], next_obs)


def test_all_from_demos_while_online_is_empty(demos):
    buffer = _buffer(demos, ratio=0.25)
    assert (buffer.sample(64).rewards >= 0).all()
    assert len(buffer.sample(64).rewards) == 64
    with pytest.raises(ValueError, match="no demos and no online data"):
        _buffer(None).sample(8)
    only_online = _buffer(None, online=20)  # no demos: SB3's sampling as it is
    assert (only_online.sample(16).rewards == -1).all()


def test_pickle_keeps_demos_and_drops_the_reward_function(demos):
    buffer = _buffer(demos, online=10)
    buffer.set_demo_reward(lambda obs, stage: stage + 0.5)
    assert np.allclose(buffer.demo_buffer.rewards[:, 0], buffer.demo_stage_rewards + 0.5)
    restored = pickle.loads(pickle.dumps(buffer))
    assert restored.demo_size == buffer.demo_size and restored._demo_reward_fn is None
    assert np.array_equal(restored.demo_buffer.observations["state"],
                          buffer.demo_buffer.observations["state"])  # fmt: skip
    restored.set_demo_reward(None)  # back to the recorded stage rewards
    assert np.array_equal(restored.demo_buffer.rewards[:, 0], restored.demo_stage_rewards)


def test_versioned_demo_reward_is_recomputed_when_the_version_changes(demos):
    buffer = _buffer(demos, online=10)
    calls, version = [], [0]
    buffer.set_demo_reward(lambda obs, stage: calls.append(1) or stage * 0 + version[0],
                           version=lambda: version[0])  # fmt: skip
    buffer.sample(8)
    buffer.sample(8)
    assert len(calls) == 1  # computed at set_demo_reward, not again for the same version
    version[0] = 3
    assert (buffer.sample(8).rewards[:2] == 3).all() and len(calls) == 2


def test_learned_demo_reward_is_the_wrappers_online_reward(demos):
    """Replaying a demo through the wrapper gives, step by step, the relabelled reward."""
    wrapper = DiscriminatorRewardWrapper(make_env(CFG), demos=demos, update_every=10**6,
                                         device="cpu", seed=0)  # fmt: skip
    wrapper.learner.update(5)
    buffer = _buffer(demos)
    buffer.set_demo_reward(_learned_demo_reward(wrapper.learner))
    episode = demos[0]
    wrapper.reset(seed=episode.seed)
    online = [wrapper.step(action)[1] for action in episode.actions]
    assert not np.allclose(online, episode.rewards)  # the learned term is there
    np.testing.assert_allclose(buffer.demo_buffer.rewards[: len(online), 0], online, atol=1e-5)


def test_images_are_stored_channel_first_and_errors_name_the_problem():
    obs_space = spaces.Dict({"rgb_top": spaces.Box(0, 255, (3, 8, 8), np.uint8),
                             "proprio": spaces.Box(-1, 1, (2,), np.float32)})  # fmt: skip
    act_space = spaces.Box(-2, 2, (1,), np.float32)
    images = np.random.default_rng(0).integers(0, 255, (4, 8, 8, 3), dtype=np.uint8)
    demo = {"observations": {"rgb_top": images, "proprio": np.zeros((4, 2)),
                             "extra": np.zeros((4, 5))},  # a key the env lacks: left out
            "actions": np.full((3, 1), 1.0), "rewards": np.zeros(3),
            "terminations": np.array([False, False, True])}  # fmt: skip
    buffer = DemoMixReplayBuffer(10, obs_space, act_space, device="cpu")
    assert buffer.add_demos([demo]) == 3
    store = buffer.demo_buffer
    assert np.array_equal(store.observations["rgb_top"][1, 0], images[1].transpose(2, 0, 1))
    assert np.array_equal(store.next_observations["rgb_top"][2, 0], images[3].transpose(2, 0, 1))
    assert store.actions[:, 0, 0].tolist() == [0.5, 0.5, 0.5]  # scaled to [-1, 1] like SAC's
    assert store.dones[:, 0].tolist() == [0.0, 0.0, 1.0]  # a true termination stays one
    seen = []
    buffer.set_demo_reward(lambda obs, stage: seen.append(obs["rgb_top"].shape) or stage)
    assert seen == [(3, 8, 8, 3)]  # the reward sees the env's HWC layout
    with pytest.raises(KeyError, match="lack \\['proprio'\\]"):
        buffer.add_demos([{**demo, "observations": {"rgb_top": images}}])
    with pytest.raises(ValueError, match="has shape \\(8, 3, 8\\)"):
        bad = {**demo, "observations": {"rgb_top": images.transpose(0, 1, 3, 2),
                                        "proprio": np.zeros((4, 2))}}  # fmt: skip
        buffer.add_demos([bad])
    with pytest.raises(ValueError, match="T\\+1=4"):
        buffer.add_demos([{**demo, "rewards": np.zeros(3), "observations": {
            "rgb_top": images[:3], "proprio": np.zeros((3, 2))}}])  # fmt: skip
    with pytest.raises(ValueError, match="demo_ratio must be in"):
        DemoMixReplayBuffer(10, obs_space, act_space, device="cpu", demo_ratio=1.0)
    # adding more demos grows the store and keeps the first ones
    assert buffer.add_demos([SimpleNamespace(**demo)]) == 3 and buffer.demo_size == 6
    assert np.array_equal(store.observations["rgb_top"], buffer.demo_buffer.observations[
        "rgb_top"][:3])  # fmt: skip
