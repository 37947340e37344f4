"""The built-in ToyStack task: check_env in every obs mode, the physics behind each stage
flag, the stage-granularity switch (``stages=1|2|3``), the dense reward, the expert's success
rate and the shipped demos. No simulator: seconds in all."""

from __future__ import annotations

import itertools
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import stagegym
from stagegym.core import OBS_MODES
from stagegym.envs.toy_stack import STAGE_SETS, toy_stack_expert_action
from stagegym.experts import get_expert
from stagegym.specs import get_spec

STACK = "StageGym/ToyStack-v0"
STATE = {"obs_mode": "state", "cameras": ()}
# state layout: gripper (2), velocity (2), closure, A (x, y, height), B (x, y), held
GRIPPER, CLOSURE, BLOCK_A, HEIGHT_A, BLOCK_B, HELD = (
    slice(0, 2),
    4,
    slice(5, 7),
    7,
    slice(8, 10),
    10,
)


@pytest.fixture(autouse=True)
def _private_cache(tmp_path, monkeypatch):
    # demos rendered here must not land in the user's real cache
    monkeypatch.setenv("STAGEGYM_CACHE", str(tmp_path / "cache"))


def _expert_episode(env: gym.Env, seed: int) -> list[tuple[float, dict[str, Any]]]:
    env.reset(seed=seed)
    steps = []
    for _ in range(env.unwrapped.horizon):
        _, reward, terminated, truncated, info = env.step(toy_stack_expert_action(env.unwrapped))
        steps.append((reward, info))
        if terminated or truncated:
            break
    return steps


def _placed(env: gym.Env, a: tuple[float, float], b: tuple[float, float], **flags: float) -> None:
    """Put A at ``a`` and B at ``b`` (A on the table, the gripper open and away unless
    ``flags`` say otherwise: ``held``, ``height``, ``closure``, ``gripper_x``...)."""
    env.reset(seed=0)
    state = env.unwrapped.get_sim_state()
    state[BLOCK_A], state[BLOCK_B] = a, b
    state[GRIPPER] = (flags.get("gripper_x", -0.9), flags.get("gripper_y", -0.9))
    state[CLOSURE] = flags.get("closure", 0.0)
    state[HEIGHT_A] = flags.get("height", 0.0)
    state[HELD] = flags.get("held", 0.0)
    env.unwrapped.set_sim_state(state)


@pytest.mark.parametrize("mode", OBS_MODES)
def test_check_env_in_every_mode(mode: str) -> None:
    env = gym.make(STACK, obs_mode=mode)
    check_env(env.unwrapped)
    obs, _ = env.reset(seed=0)
    images = {"rgb_top", "rgb_hand"} if mode != "state" else set()
    state = {"state"} if mode != "rgb" else set()
    assert set(obs) == images | state | {"proprio"}
    assert obs["proprio"].shape == (5,)
    if state:
        assert obs["state"].shape == (11,)
    if images:
        assert obs["rgb_top"].shape == (64, 64, 3) and obs["rgb_top"].dtype == np.uint8


def test_spec_row() -> None:
    spec = get_spec("ToyStack")
    assert spec.stage_names == ("block_a_grasped", "block_a_above_b", "success")
    assert spec.horizon == 150 and spec.backend == "builtin" and not spec.in_paper
    assert gym.spec(STACK).max_episode_steps == 150
    assert STAGE_SETS[3] == spec.stage_names


def test_expert_passes_the_stages_in_order_and_truncates_at_the_horizon() -> None:
    env = gym.make(STACK, **STATE)
    steps = _expert_episode(env, seed=4)
    stages = [info["stage"] for _, info in steps]
    assert len(steps) == 150 and steps[-1][1]["success"]
    first = [stages.index(k) for k in (1, 2, 3)]
    assert first == sorted(first) and stages[0] == 0
    assert all(b >= a for a, b in itertools.pairwise(stages))  # no stage lost
    assert [r for r, _ in steps] == stages


def test_expert_success_rate_over_100_seeds() -> None:
    env = gym.make(STACK, **STATE)
    expert = get_expert(STACK)
    assert expert.name == "toy-stack-scripted"
    successes = 0
    for seed in range(100):
        obs, info = env.reset(seed=seed)
        expert.reset(env.unwrapped)
        for _ in range(150):
            obs, _, _, _, info = env.step(expert.act(env.unwrapped, obs))
        successes += info["success"] and info["max_stage"] == 3
    print(f"ToyStack expert: {successes}/100 seeds")
    assert successes >= 95


def test_a_block_let_go_off_centre_on_b_is_not_success() -> None:
    env = gym.make(STACK, **STATE)
    # held 0.04 off B's centre: above B (stage 2), and still on B's top once let go
    _placed(env, (0.34, 0.3), (0.3, 0.3), held=1.0, height=0.2, closure=1.0, gripper_x=0.34,
            gripper_y=0.3)  # fmt: skip
    assert env.unwrapped.evaluate() == {
        "block_a_grasped": True,
        "block_a_above_b": True,
        "success": False,
    }
    for _ in range(2):
        *_, info = env.step(np.array([0.0, 0.0, -1.0], np.float32))
    state = env.unwrapped.get_sim_state()
    assert state[HELD] == 0.0 and state[HEIGHT_A] == pytest.approx(0.12)  # resting on B
    assert info["stage"] == 0 and not info["success"]


def test_a_centred_block_let_go_on_b_is_success_and_stays() -> None:
    env = gym.make(STACK, **STATE)
    _placed(env, (0.305, 0.3), (0.3, 0.3), held=1.0, height=0.2, closure=1.0, gripper_x=0.305,
            gripper_y=0.3)  # fmt: skip
    infos = [env.step(np.array([0.0, 0.0, -1.0], np.float32))[-1] for _ in range(5)]
    assert [i["stage"] for i in infos] == [2, 3, 3, 3, 3]
    assert infos[-1]["stage_flags"] == {
        "block_a_grasped": False,
        "block_a_above_b": False,
        "success": True,
    }


def test_a_block_let_go_over_b_s_edge_slides_off_onto_the_table() -> None:
    env = gym.make(STACK, **STATE)
    _placed(env, (0.39, 0.3), (0.3, 0.3), held=1.0, height=0.2, closure=1.0, gripper_x=0.39,
            gripper_y=0.3)  # fmt: skip
    for _ in range(2):
        env.step(np.array([0.0, 0.0, -1.0], np.float32))
    state = env.unwrapped.get_sim_state()
    assert state[HEIGHT_A] == 0.0 and state[BLOCK_A][0] == pytest.approx(0.42)  # clear of B
    assert not env.unwrapped.evaluate()["success"]


def test_grasping_needs_a_closed_gripper_next_to_a_and_b_never_moves() -> None:
    env = gym.make(STACK, **STATE)
    _placed(env, (0.0, 0.0), (0.5, 0.5), gripper_x=0.12, gripper_y=0.0)
    for _ in range(3):  # closed, but 0.12 away: nothing held
        env.step(np.array([0.0, 0.0, 1.0], np.float32))
    assert not env.unwrapped.evaluate()["block_a_grasped"]
    env.step(np.array([-1.0, 0.0, 1.0], np.float32))  # 0.095, then 0.07 away: grasps
    assert env.unwrapped.evaluate()["block_a_grasped"]
    for _ in range(5):
        env.step(np.array([1.0, 1.0, 1.0], np.float32))
    state = env.unwrapped.get_sim_state()
    np.testing.assert_allclose(state[BLOCK_A] - state[GRIPPER], (-0.07, 0.0), atol=1e-9)
    np.testing.assert_allclose(state[BLOCK_B], (0.5, 0.5))


@pytest.mark.parametrize("stages", [1, 2, 3])
def test_the_stages_switch(stages: int) -> None:
    env = gym.make(STACK, stages=stages, **STATE)
    names = STAGE_SETS[stages]
    assert env.unwrapped.num_stages == stages == len(env.unwrapped.stage_names)
    assert env.unwrapped.stage_names == names and names[-1] == "success"
    full = _expert_episode(gym.make(STACK, **STATE), seed=6)
    steps = _expert_episode(env, seed=6)
    for (reward, info), (_, full_info) in zip(steps, full, strict=True):
        assert set(info["stage_flags"]) == set(names)
        assert info["stage_flags"] == {k: full_info["stage_flags"][k] for k in names}
        assert reward == info["stage"] == stagegym.stage_reward(info["stage_flags"], names)
        assert 0 <= reward <= stages
    assert steps[-1][1]["max_stage"] == stages and steps[-1][1]["success"]
    # every level up to N is reached along the expert's episode
    assert sorted({info["stage"] for _, info in steps}) == list(range(stages + 1))


def test_one_stage_rewards_as_the_success_reward_mode_does() -> None:
    one = [r for r, _ in _expert_episode(gym.make(STACK, stages=1, **STATE), seed=8)]
    for stages in (1, 2, 3):
        success = gym.make(STACK, stages=stages, reward_mode="success", **STATE)
        assert [r for r, _ in _expert_episode(success, seed=8)] == one
    assert set(one) == {0.0, 1.0} and one[-1] == 1.0


def test_the_dense_reward_is_staged_and_highest_at_success() -> None:
    for stages in (1, 3):  # the dense reward does not depend on the stage granularity
        steps = _expert_episode(gym.make(STACK, reward_mode="dense", stages=stages, **STATE), 2)
        rewards = np.array([r for r, _ in steps])
        full = [info["stage_flags"] for _, info in _expert_episode(gym.make(STACK, **STATE), 2)]
        stage = np.array([sum(f.values()) if not f["success"] else 3 for f in full])
        assert rewards.max() == rewards[-1] == 6.0 and (rewards[stage < 3] < 5.0).all()
        for k in (0, 1, 2):  # each stage's band lies above the one before
            assert rewards[stage == k].min() >= k - 1e-9
        assert len(set(rewards.round(6))) > 20


@pytest.mark.parametrize("bad", [0, 4, -1, 2.0, "3", None, True])
def test_bad_stage_counts_are_refused(bad: Any) -> None:
    with pytest.raises(ValueError, match="stages must be 1, 2 or 3"):
        gym.make(STACK, stages=bad)


def test_a_mistyped_stages_keyword_is_named() -> None:
    with pytest.raises(TypeError, match=r"'stage'.*Did you mean 'stages'"):
        gym.make(STACK, stage=2)


def test_reset_is_deterministic_and_state_round_trips() -> None:
    env = gym.make(STACK, obs_mode="rgb+state")
    a, _ = env.reset(seed=21)
    b, _ = gym.make(STACK, obs_mode="rgb+state").reset(seed=21)
    assert all(a[k].tobytes() == b[k].tobytes() for k in a)
    for _ in range(30):
        env.step(toy_stack_expert_action(env.unwrapped))
    state, obs = env.unwrapped.get_sim_state(), env.unwrapped.observe()
    env.reset(seed=22)
    env.unwrapped.set_sim_state(state)
    again = env.unwrapped.observe()
    assert all(np.array_equal(obs[k], again[k]) for k in obs)


def test_the_top_camera_shows_a_and_b_upright_and_a_held_block_s_shadow() -> None:
    env = gym.make(STACK, image_size=64)
    _placed(env, (0.5, 0.8), (-0.5, -0.8))
    top = env.unwrapped.observe()["rgb_top"]
    red = np.argwhere((top == (210, 40, 40)).all(-1))
    yellow = np.argwhere((top == (235, 185, 40)).all(-1))
    assert red[:, 0].mean() < 16 and red[:, 1].mean() > 40  # A top right
    assert yellow[:, 0].mean() > 48 and yellow[:, 1].mean() < 24  # B bottom left
    assert not (top == (120, 120, 120)).all(-1).any()
    _placed(env, (0.0, 0.0), (0.5, 0.5), held=1.0, height=0.2, closure=1.0, gripper_x=0.0,
            gripper_y=0.0)  # fmt: skip
    assert (env.unwrapped.observe()["rgb_top"] == (120, 120, 120)).all(-1).any()


def test_make_vec_async_with_the_stages_switch() -> None:
    vec = gym.make_vec(STACK, num_envs=2, vectorization_mode="async", stages=2, **STATE)
    try:
        assert vec.get_attr("num_stages") == (2, 2)
        vec.reset(seed=0)
        _, reward, _, _, info = vec.step(np.zeros((2, 3), np.float32))
        assert reward.shape == (2,) and set(info["stage_flags"]) >= {"block_a_grasped"}
    finally:
        vec.close()


def test_the_shipped_demos_load_validate_and_reach_every_stage() -> None:
    from stagegym.demos import DemoMismatchError, load
    from stagegym.demos.generate import verify_shipped
    from stagegym.demos.manifest import read_manifest

    entry = read_manifest()["datasets"][STACK]
    assert entry["count"] == 10 and entry["expert"] == "toy-stack-scripted"
    assert entry["replay_reproduces"] == "10/10"
    result = verify_shipped(STACK)  # hash, count, success, validate, replay of all ten
    assert result.ok and result.replayed == result.open_loop == 10
    with load(STACK, obs_mode="state", cameras=()) as ds:
        assert len(ds) == 10 and ds.num_stages == 3
        ds.validate(gym.make(STACK, obs_mode="state", cameras=()))
        for episode in ds:
            assert episode.success and episode.max_stage == 3
            assert set(np.unique(episode.rewards)) == {0.0, 1.0, 2.0, 3.0}
            assert episode.observations["state"].shape == (151, 11)
        batch = ds.sample(8, horizon=3)
        assert batch["stage_labels"].shape == (8, 3) and batch["stage_labels"].max() <= 3
    two = gym.make(STACK, stages=2, obs_mode="state", cameras=())
    with load(STACK, obs_mode="state", cameras=()) as ds, pytest.raises(DemoMismatchError):
        ds.validate(two)  # a 2-stage env is not the one the 3-stage demos were recorded in


def test_demos_recorded_at_two_stages_keep_them_through_replay_and_rendering(tmp_path) -> None:
    from stagegym.demos import RecordDemos, load
    from stagegym.demos.generate import verify_replay

    path = tmp_path / "two.hdf5"
    env = RecordDemos(gym.make(STACK, stages=2, **STATE), path, record_observations=False)
    for seed in (0, 1):
        _expert_episode(env, seed)
    env.close()
    with load(path, render=False) as ds:
        assert ds.env_kwargs["stages"] == 2 and ds.num_stages == 2
        assert ds.stage_histogram() == {0: 0, 1: 0, 2: 2}
    assert verify_replay(path)[:3] == (2, 2, 2)
    with load(path, image_size=32) as ds:  # re-rendered in a 2-stage env, with cameras
        assert ds[0].observations["rgb_top"].shape == (151, 32, 32, 3)
        ds.validate(gym.make(STACK, **ds.env_kwargs))


@pytest.mark.parametrize("stages", [1, 2])
def test_demos_relabelled_at_another_granularity_pay_its_stage_rewards(stages: int) -> None:
    from types import SimpleNamespace

    from stagegym.demos import load
    from stagegym.training import make_env, relabel_stages

    episodes = list(load("ToyStack", obs_mode="state", cameras=[]))[:3]
    cfg = SimpleNamespace(task="ToyStack", obs="state", image_size=None, stages=stages)
    relabelled = relabel_stages(episodes, make_env(cfg))
    full_to_coarse = {1: {0: 0, 1: 0, 2: 0, 3: 1}, 2: {0: 0, 1: 1, 2: 1, 3: 2}}[stages]
    for before, after in zip(episodes, relabelled, strict=True):
        expected = [full_to_coarse[int(r)] for r in before.rewards]
        assert after.rewards.tolist() == expected
        assert after.max_stage == stages and after.success
