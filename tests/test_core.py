"""The shared step contract, exercised on the built-in task (no simulator needed)."""

from __future__ import annotations

import sys
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from stagegym.core import require_simulator, stage_reward
from stagegym.envs.toy import ToyPickPlace, toy_expert_action
from stagegym.errors import SimulatorNotInstalledError
from stagegym.specs import BACKENDS

TOY = "StageGym/ToyPickPlace-v0"


@pytest.fixture
def env() -> gym.Env:
    env = gym.make(TOY)
    yield env
    env.close()


def _run_expert(env: gym.Env, seed: int) -> list[tuple[float, dict]]:
    env.reset(seed=seed)
    steps = []
    for _ in range(env.unwrapped.horizon):
        _, r, term, trunc, info = env.step(toy_expert_action(env.unwrapped))
        steps.append((r, info))
        if term or trunc:
            break
    return steps


def test_check_env_builtin() -> None:
    check_env(gym.make(TOY).unwrapped)
    check_env(gym.make(TOY, obs_mode="state", cameras=()).unwrapped)


def test_spaces_and_info_keys(env: gym.Env) -> None:
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert obs["rgb_top"].dtype == np.uint8 and obs["rgb_top"].shape == (64, 64, 3)
    assert obs["proprio"].dtype == np.float32
    assert env.action_space == gym.spaces.Box(-1, 1, (3,), np.float32)
    for i in (info, env.step(env.action_space.sample())[-1]):
        assert {"stage", "success", "max_stage", "stage_flags"} <= set(i)
        assert set(i["stage_flags"]) == {"block_grasped", "success"}
        assert isinstance(i["stage"], int) and isinstance(i["success"], bool)


def test_stage_reward_ors_each_condition_with_success() -> None:
    names = ("a", "b", "success")
    assert stage_reward({"a": False, "b": False, "success": False}, names) == 0
    assert stage_reward({"a": True, "b": False, "success": False}, names) == 1
    assert stage_reward({"a": False, "b": True, "success": False}, names) == 1
    assert stage_reward({"a": True, "b": True, "success": False}, names) == 2
    assert stage_reward({"a": False, "b": False, "success": True}, names) == 3


def test_block_at_goal_without_grasp_is_full_stage(env: gym.Env) -> None:
    env.reset(seed=0)
    state = env.unwrapped.get_sim_state()
    state[5:7] = state[7:9]  # block onto the goal, not held
    env.unwrapped.set_sim_state(state)
    _, r, _, _, info = env.step(np.zeros(3, np.float32))
    assert info["stage_flags"] == {"block_grasped": False, "success": True}
    assert r == 2.0 and info["stage"] == 2 and info["success"]


def test_expert_passes_through_the_stages(env: gym.Env) -> None:
    steps = _run_expert(env, seed=5)
    rewards = [r for r, _ in steps]
    assert rewards[0] in (0.0, 1.0) and rewards[-1] == 2.0
    assert 1.0 in rewards  # grasped before success
    assert steps[-1][1]["max_stage"] == 2


@pytest.mark.parametrize("stages", [None, 1, 2, 3])
def test_stage_progress_nears_zero_through_the_expert_s_stages(stages: int | None) -> None:
    from stagegym.envs.toy_stack import toy_stack_expert_action

    if stages is None:
        env, expert = gym.make("StageGym/ToyPickPlace-v0", obs_mode="state"), toy_expert_action
    else:
        env = gym.make("StageGym/ToyStack-v0", obs_mode="state", stages=stages)
        expert = toy_stack_expert_action
    env.reset(seed=5)
    base = env.unwrapped
    by_stage: dict[int, list[float]] = {0: [base.stage_progress()]}
    for _ in range(100):
        *_, info = env.step(expert(base))
        by_stage.setdefault(info["stage"], []).append(base.stage_progress())
    for stage in range(base.num_stages):  # each stage ends nearer its next one than it began
        assert by_stage[stage][-1] > by_stage[stage][0], (stage, by_stage[stage])
        assert all(v < 0 for v in by_stage[stage])
    assert set(by_stage[base.num_stages]) == {0.0}


def test_horizon_truncates_at_100_agent_steps(env: gym.Env) -> None:
    env.reset(seed=0)
    for t in range(1, 101):
        _, _, term, trunc, _ = env.step(np.zeros(3, np.float32))
        assert not term
        assert trunc == (t == 100)


def test_action_repeat_moves_twice(env: gym.Env) -> None:
    obs, _ = env.reset(seed=0)
    start = obs["proprio"][:2].copy()
    action = np.array([1.0, 0.0, -1.0], np.float32)
    obs, *_ = env.step(action)
    moved = obs["proprio"][0] - start[0]
    expected = min(2 * 0.05, 1.0 - start[0])
    assert moved == pytest.approx(expected, abs=1e-6)


def test_reward_modes_and_terminate_on_success() -> None:
    for mode in ("success", "dense"):
        env = gym.make(TOY, reward_mode=mode)
        steps = _run_expert(env, seed=2)
        rewards = np.array([r for r, _ in steps])
        if mode == "success":
            assert set(rewards) <= {0.0, 1.0} and rewards[-1] == 1.0
        else:
            assert len(set(rewards.round(6))) > 10 and rewards[-1] == 3.0
    env = gym.make(TOY, terminate_on_success=True)
    steps = _run_expert(env, seed=2)
    assert steps[-1][1]["success"] and len(steps) < 100


@pytest.mark.parametrize(
    ("value", "terminates"),
    [("false", False), ("FALSE", False), ("0", False), (0, False), ("True", True), ("1", True)],
)
def test_terminate_on_success_from_a_string(value: Any, terminates: bool) -> None:
    # bool("false") is True: a string from a command line or a JSON file must not end the
    # episode at success when it says false
    env = gym.make(TOY, obs_mode="state", terminate_on_success=value)
    assert env.unwrapped.terminate_on_success is terminates
    steps = _run_expert(env, seed=2)
    assert (len(steps) < 100) is terminates


@pytest.mark.parametrize("value", ["no", "yes", "", "off", 2, None, 0.5])
def test_terminate_on_success_refuses_what_is_not_a_bool(value: Any) -> None:
    with pytest.raises(ValueError, match=r"terminate_on_success must be a bool .*, got"):
        gym.make(TOY, obs_mode="state", terminate_on_success=value)


def test_reset_is_deterministic(env: gym.Env) -> None:
    obs_a, _ = env.reset(seed=123)
    other = gym.make(TOY)
    obs_b, _ = other.reset(seed=123)
    for key in obs_a:
        assert obs_a[key].tobytes() == obs_b[key].tobytes()
    obs_c, _ = env.reset(seed=124)
    assert obs_a["rgb_top"].tobytes() != obs_c["rgb_top"].tobytes()
    # unseeded resets after a seeded one follow the env's generator: reproducible too
    env.reset(seed=7)
    seq_a = [env.reset()[1]["seed"] for _ in range(3)]
    env.reset(seed=7)
    seq_b = [env.reset()[1]["seed"] for _ in range(3)]
    assert seq_a == seq_b and len(set(seq_a)) == 3


def test_same_actions_same_trajectory() -> None:
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (50, 3)).astype(np.float32)
    runs = []
    for _ in range(2):
        env = gym.make(TOY)
        env.reset(seed=9)
        runs.append([env.step(a)[0]["rgb_top"].tobytes() for a in actions])
    assert runs[0] == runs[1]


def test_sim_state_round_trip(env: gym.Env) -> None:
    env.reset(seed=3)
    for _ in range(10):
        env.step(toy_expert_action(env.unwrapped))
    state = env.unwrapped.get_sim_state()
    obs = env.unwrapped.observe()
    env.reset(seed=4)
    env.unwrapped.set_sim_state(state)
    again = env.unwrapped.observe()
    assert all(np.array_equal(obs[k], again[k]) for k in obs)


@pytest.mark.parametrize(
    ("action", "error", "pattern"),
    [
        (np.zeros(4, np.float32), ValueError, r"shape \(4,\), expected \(3,\)"),
        (np.zeros((1, 3), np.float32), ValueError, "shape"),
        (np.array([0.0, np.nan, 0.0], np.float32), ValueError, "NaN"),
        (np.array([0.0, np.inf, 0.0]), ValueError, "inf"),
        ("left", TypeError, "numeric"),
    ],
)
def test_bad_actions_raise_clearly(env: gym.Env, action, error, pattern) -> None:
    env.reset(seed=0)
    with pytest.raises(error, match=pattern):
        env.unwrapped.step(action)


def test_step_before_reset_and_bad_kwargs() -> None:
    raw = ToyPickPlace()
    with pytest.raises(RuntimeError, match="reset"):
        raw.step(np.zeros(3, np.float32))
    with pytest.raises(TypeError, match=r"'imgae_size'.*Did you mean 'image_size'"):
        gym.make(TOY, imgae_size=32)
    with pytest.raises(ValueError, match="reward_mode"):
        gym.make(TOY, reward_mode="sparse")
    with pytest.raises(ValueError, match="unknown camera"):
        gym.make(TOY, cameras=("wrist",))
    with pytest.raises(ValueError, match="obs_mode='state'"):
        gym.make(TOY, cameras=())


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("abc", "image_size must be an integer number of pixels, got 'abc'"),
        (64.7, "image_size must be a whole number of pixels, got 64.7"),
        (10000, r"image_size must be in \[8, 2048\], got 10000"),
        (4, r"image_size must be in \[8, 2048\], got 4"),
        (True, "image_size must be an integer"),
    ],
)
def test_bad_image_size_names_the_parameter(value: Any, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        gym.make(TOY, image_size=value)


def test_image_size_and_camera_overrides() -> None:
    env = gym.make(TOY, image_size=32, cameras=("hand",), obs_mode="rgb+state")
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"rgb_hand", "proprio", "state"}
    assert obs["rgb_hand"].shape == (32, 32, 3) and obs["state"].shape == (10,)
    assert env.observation_space.contains(obs)


def test_render_rgb_array() -> None:
    env = gym.make(TOY, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.shape == (64, 64, 3) and frame.std() > 0


def test_images_upright() -> None:
    env = gym.make(TOY)
    env.reset(seed=0)
    state = env.unwrapped.get_sim_state()
    state[0:2] = (0.0, 0.9)  # gripper near the top edge of the table
    env.unwrapped.set_sim_state(state)
    top = env.unwrapped.observe()["rgb_top"]
    rows = np.where((top == (60, 90, 230)).all(-1))[0]
    assert rows.size and rows.mean() < 8  # drawn in the top rows, not mirrored


def test_missing_simulator_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(BACKENDS, "maniskill", ("no_such_sim_module", "maniskill", "ManiSkill3"))
    with pytest.raises(SimulatorNotInstalledError, match=r"pip install 'stagegym\[maniskill\]'"):
        require_simulator("maniskill", "StageGym/PickPlace-v0")


@pytest.mark.parametrize(
    ("task", "extra", "module"),
    [
        ("StageGym/MetaWorldAssembly-v0", "metaworld", "metaworld"),
        ("StageGym/MetaWorldAssembly-v0", "metaworld", "mujoco"),
        ("StageGym/RobosuiteLift-v0", "robosuite", "robosuite"),
        ("StageGym/RobosuiteLift-v0", "robosuite", "mujoco"),
        ("StageGym/FrankaKitchen-v0", "robotics", "gymnasium_robotics"),
        ("StageGym/FrankaKitchen-v0", "robotics", "mujoco"),
    ],
)
def test_a_missing_extra_is_named_before_rendering_is_set_up(
    monkeypatch: pytest.MonkeyPatch, task: str, extra: str, module: str
) -> None:
    from stagegym.envs import _mujoco

    def no_gl() -> str:
        raise _mujoco.MujocoGLError("no headless OpenGL here: Install EGL")

    monkeypatch.setitem(sys.modules, module, None)  # as if not installed
    monkeypatch.setattr(_mujoco, "ensure_mujoco_gl", no_gl)
    for kwargs in ({}, {"obs_mode": "state"}):
        with pytest.raises(SimulatorNotInstalledError, match=rf"pip install 'stagegym\[{extra}\]'"):
            gym.make(task, **kwargs)


def test_max_episode_steps_above_the_horizon_is_refused_and_below_honoured() -> None:
    env = gym.make(TOY, obs_mode="state", max_episode_steps=200)
    assert env.spec is not None and env.spec.max_episode_steps == 200
    with pytest.raises(ValueError, match=r"max_episode_steps=200 .* horizon of 100 steps"):
        env.reset(seed=0)
    for limit, length in ((40, 40), (100, 100), (-1, 100)):  # -1: no TimeLimit at all
        env = gym.make(TOY, obs_mode="state", terminate_on_success=False, max_episode_steps=limit)
        env.reset(seed=0)
        steps = 1
        while not any(env.step(env.action_space.sample())[2:4]):
            steps += 1
        assert steps == length, limit


def test_make_vec_async() -> None:
    vec = gym.make_vec(TOY, num_envs=2, vectorization_mode="async")
    obs, info = vec.reset(seed=0)
    assert obs["rgb_top"].shape == (2, 64, 64, 3)
    _, reward, _, _, info = vec.step(np.zeros((2, 3), np.float32))
    assert reward.shape == (2,) and info["stage"].shape == (2,)
    vec.close()
