"""DiscriminatorRewardWrapper: it learns a dense stage reward that rises with task progress.

The learning tests train on a task's demos plus a few collected episodes, then compare the
learned term along held-out successful expert episodes with rollouts that fail in the same
stage: the public DEMO3 release never switches this term on, so we check it does something.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch

import stagegym
from stagegym.demos import Episode, load
from stagegym.envs.toy import toy_expert_action
from stagegym.envs.toy_stack import toy_stack_expert_action
from stagegym.reward import RewardConfig
from stagegym.reward.learner import StageRewardLearner
from stagegym.wrappers import DiscriminatorRewardVectorWrapper, DiscriminatorRewardWrapper

TOY = "StageGym/ToyPickPlace-v0"
STATE = {"obs_mode": "state", "cameras": ()}
Policy = Callable[[Any, dict[str, np.ndarray]], np.ndarray]


# --------------------------------------------------------------------------- helpers
def rollout(env: gym.Env, policy: Policy, seed: int, steps: int = 100) -> Episode:
    """One episode as a demos Episode; ``attrs["learned"]`` holds the learned term per step."""
    obs, info = env.reset(seed=seed)
    rows, actions, rewards, learned = [obs], [], [], []
    for _ in range(steps):
        action = policy(env.unwrapped, obs)
        obs, _, terminated, truncated, info = env.step(action)
        rows.append(obs)
        actions.append(action)
        rewards.append(info["stage"])
        learned.append(info.get("learned_reward", 0.0))
        if terminated or truncated:
            break
    t = len(actions)
    return Episode(
        observations={k: np.stack([r[k] for r in rows]) for k in rows[0]},
        actions=np.asarray(actions, np.float32),
        rewards=np.asarray(rewards, np.float32),
        terminations=np.zeros(t, bool),
        truncations=np.arange(t) == t - 1,
        seed=seed,
        success=bool(info["success"]),
        max_stage=int(info["max_stage"]),
        attrs={"learned": np.asarray(learned)},
    )


def rise(episode: Episode, stage: int, window: int = 2) -> float | None:
    """How much the learned term grows from the start to the end of the ``stage`` segment."""
    learned = episode.attrs["learned"][episode.rewards == stage]
    if len(learned) < 2 * window:
        return None
    return float(learned[-window:].mean() - learned[:window].mean())


def compare(
    env: gym.Env, expert: Policy, failures: dict[int, Policy], seeds: range
) -> dict[int, tuple[float, float, float, float]]:
    """Per stage: (rise along successes, rise along failures, mean learned term over the
    last 10 steps before successes leave the stage, mean along failures), averaged over
    ``seeds``. ``failures[k]`` fails in stage k."""
    out = {}
    for stage, failing in failures.items():
        ok = [rollout(env, expert, s) for s in seeds]
        bad = [rollout(env, failing, s) for s in seeds]
        assert all(e.success for e in ok), "the expert should solve the held-out seeds"
        assert not any(e.success for e in bad) and all(e.max_stage == stage for e in bad)
        rises_ok = [r for r in (rise(e, stage) for e in ok) if r is not None]
        rises_bad = [r for r in (rise(e, stage) for e in bad) if r is not None]
        mean_ok = np.mean([e.attrs["learned"][e.rewards == stage][-10:].mean() for e in ok])
        mean_bad = np.mean([e.attrs["learned"][e.rewards == stage].mean() for e in bad])
        assert rises_ok and rises_bad
        out[stage] = (np.mean(rises_ok), np.mean(rises_bad), mean_ok, mean_bad)
    return out


def _toy_expert(env: Any, obs: dict) -> np.ndarray:
    return toy_expert_action(env)


def _toy_random(seed: int) -> Policy:
    rng = np.random.default_rng(seed)
    return lambda env, obs: rng.uniform(-1, 1, 3).astype(np.float32)


def _toy_misplace(env: Any, obs: dict) -> np.ndarray:
    """Grasp like the expert, then carry the block to the mirror image of the goal."""
    action = toy_expert_action(env)
    if env._held:
        action[:2] = np.clip((-env._goal - env._gripper) / 0.1, -1.0, 1.0)
    return action


def _toy_noisy(p: float, seed: int) -> Policy:
    rng = np.random.default_rng(seed)

    def policy(env: Any, obs: dict) -> np.ndarray:
        if rng.random() < p:
            return rng.uniform(-1, 1, 3).astype(np.float32)
        return toy_expert_action(env)

    return policy


@pytest.fixture(autouse=True, scope="module")
def _one_torch_thread():
    # small nets: one thread is as fast, and CI runs two test workers on two cores
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


# --------------------------------------------------------------------------- toy task
@pytest.fixture(scope="module")
def toy_demos() -> Any:
    return load("ToyPickPlace", obs_mode="state", cameras=())


@pytest.fixture(scope="module")
def trained_toy(toy_demos: Any) -> DiscriminatorRewardWrapper:
    env = DiscriminatorRewardWrapper(
        gym.make(TOY, **STATE), demos=toy_demos, update_every=100, gradient_steps=10, seed=0
    )
    collectors = [_toy_random(1), _toy_misplace, _toy_noisy(0.5, 2), _toy_noisy(0.8, 3)]
    for i in range(12):
        rollout(env, collectors[i % 4], seed=1000 + i)
    assert env.learner.num_updates == 12 * 10  # learned online, every 100 steps
    env.learner.update(200)
    return env


def test_toy_learned_reward_rises_towards_the_next_stage(trained_toy) -> None:
    stats = compare(
        trained_toy,
        _toy_expert,
        {0: _toy_random(7), 1: _toy_misplace},
        range(100, 106),
    )
    print("toy (rise ok, rise failed, mean ok, mean failed) per stage:", stats)
    for stage, (rise_ok, rise_bad, mean_ok, mean_bad) in stats.items():
        assert rise_ok > rise_bad + 0.05, (stage, stats)
        assert mean_ok > mean_bad + 0.1, (stage, stats)


def test_toy_dense_reward_is_in_band_and_info_keeps_the_sparse_reward(trained_toy) -> None:
    env, beta = trained_toy, trained_toy.learner.beta
    _, info = env.reset(seed=5)
    learned = []
    for _ in range(100):
        _, reward, _, _, info = env.step(toy_expert_action(env.unwrapped))
        stage = info["stage"]
        assert info["stage_reward"] == stage
        assert reward == pytest.approx(stage + info["learned_reward"])
        if stage < env.unwrapped.num_stages:
            assert stage - beta <= reward <= stage + beta
        else:
            assert reward == stage and info["learned_reward"] == 0.0
        learned.append(info["learned_reward"])
    assert np.abs(learned).max() > 0.05  # switched on, unlike the public release


def test_untrained_learned_term_is_zero() -> None:
    env = DiscriminatorRewardWrapper(gym.make(TOY, **STATE), update_every=10_000, seed=0)
    env.reset(seed=0)
    _, reward, _, _, info = env.step(env.action_space.sample())
    assert info["learned_reward"] == 0.0 and reward == info["stage_reward"]


# --------------------------------------------------------------------------- 3 stages
STACK = "StageGym/ToyStack-v0"


def _stack_expert(env: Any, obs: dict) -> np.ndarray:
    return toy_stack_expert_action(env)


def _stack_carry_away(env: Any, obs: dict) -> np.ndarray:
    """Grasp A like the expert, then carry it to the corner away from B (fails in stage 1)."""
    action = toy_stack_expert_action(env)
    if env._held:
        away = -np.sign(env._block_b) * 0.9
        action[:2] = np.clip((away - env._gripper) / 0.05, -1.0, 1.0)
        action[2] = 1.0
    return action


def _stack_hover(env: Any, obs: dict) -> np.ndarray:
    """Carry A over B like the expert, but never let it go (fails in stage 2)."""
    action = toy_stack_expert_action(env)
    action[2] = 1.0
    return action


def _stack_noisy(p: float, seed: int) -> Policy:
    rng = np.random.default_rng(seed)

    def policy(env: Any, obs: dict) -> np.ndarray:
        if rng.random() < p:
            return rng.uniform(-1, 1, 3).astype(np.float32)
        return toy_stack_expert_action(env)

    return policy


@pytest.fixture(scope="module")
def trained_stack() -> DiscriminatorRewardWrapper:
    demos = load("ToyStack", obs_mode="state", cameras=())
    env = DiscriminatorRewardWrapper(
        gym.make(STACK, **STATE), demos=demos, update_every=150, gradient_steps=10, seed=0
    )
    collectors = [_toy_random(1), _stack_carry_away, _stack_hover, _stack_noisy(0.5, 2)]
    for i in range(12):
        rollout(env, collectors[i % 4], seed=1000 + i, steps=150)
    assert env.learner.num_updates == 12 * 10  # learned online, every 150 steps
    env.learner.update(200)
    return env


def test_three_stage_learned_reward_separates_progress_in_every_stage(trained_stack) -> None:
    """One discriminator per stage k < 3; along held-out expert episodes each stage's learned
    term is above that of rollouts stuck in the same stage, and it rises along the carrying
    (1) and the centring and letting go (2) the stuck ones never finish."""
    assert trained_stack.learner.num_stages == 3
    stats = compare(
        trained_stack,
        _stack_expert,
        {0: _toy_random(7), 1: _stack_carry_away, 2: _stack_hover},
        range(100, 106),
    )
    print("stack (rise ok, rise failed, mean ok, mean failed) per stage:", stats)
    for stage, (rise_ok, rise_bad, mean_ok, mean_bad) in stats.items():
        assert mean_ok > mean_bad + 0.1, (stage, stats)
        if stage > 0:
            assert rise_ok > rise_bad + 0.05, (stage, stats)


def test_three_stage_dense_reward_is_in_band_at_every_stage(trained_stack) -> None:
    env, beta = trained_stack, trained_stack.learner.beta
    env.reset(seed=5)
    learned: dict[int, list[float]] = {0: [], 1: [], 2: []}
    for _ in range(100):
        _, reward, _, _, info = env.step(toy_stack_expert_action(env.unwrapped))
        stage = info["stage"]
        assert info["stage_reward"] == stage
        if stage < 3:
            assert stage - beta <= reward <= stage + beta
            learned[stage].append(info["learned_reward"])
        else:
            assert reward == stage == 3 and info["learned_reward"] == 0.0
    assert all(np.abs(values).max() > 0.05 for values in learned.values()), learned


def test_fewer_stages_of_the_same_task_give_fewer_discriminators() -> None:
    for stages in (1, 2):
        env = DiscriminatorRewardWrapper(gym.make(STACK, stages=stages, **STATE), seed=0)
        assert env.learner.num_stages == stages
        env.reset(seed=0)
        _, reward, _, _, info = env.step(np.zeros(3, np.float32))
        assert 0 <= info["stage_reward"] <= stages and reward == info["stage_reward"]


def _run(env: gym.Env, seed: int, steps: int) -> list[float]:
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    out = []
    for _ in range(steps):
        _, reward, term, trunc, _ = env.step(rng.uniform(-1, 1, 3).astype(np.float32))
        out.append(reward)
        if term or trunc:
            env.reset()
    return out


def test_deterministic_under_a_seed(toy_demos) -> None:
    def make(seed: int) -> DiscriminatorRewardWrapper:
        return DiscriminatorRewardWrapper(
            gym.make(TOY, **STATE), demos=toy_demos, update_every=25, gradient_steps=3, seed=seed
        )

    torch.manual_seed(123)
    state = torch.get_rng_state()
    a, b, c = _run(make(0), 3, 150), _run(make(0), 3, 150), _run(make(1), 3, 150)
    assert a == b
    assert a != c
    assert torch.equal(torch.get_rng_state(), state)  # the global RNG is left alone


def test_save_and_load_roundtrip(trained_toy, tmp_path) -> None:
    path = trained_toy.save(tmp_path / "reward.pt", buffers=True)
    fresh = DiscriminatorRewardWrapper(gym.make(TOY, **STATE), seed=99)
    fresh.load(path)
    assert fresh.learner.num_updates == trained_toy.learner.num_updates
    assert fresh.learner.online.size == trained_toy.learner.online.size
    batch = trained_toy.learner.demos.sample(np.random.default_rng(0), 64)
    np.testing.assert_array_equal(
        fresh.learner.logits(batch[0], batch[1]), trained_toy.learner.logits(batch[0], batch[1])
    )
    other = DiscriminatorRewardWrapper(gym.make(TOY, obs_mode="rgb+state"), seed=0)
    with pytest.raises(ValueError, match="keys"):
        other.load(path)


def test_bootstrapped_targets_learn_rises_and_resume_with_their_slow_copy(
    toy_demos, tmp_path
) -> None:
    env = DiscriminatorRewardWrapper(
        gym.make(TOY, **STATE), demos=toy_demos, update_every=100, gradient_steps=10, seed=0,
        bootstrap=True,
    )  # fmt: skip
    collectors = [_toy_random(1), _toy_misplace, _toy_noisy(0.5, 2), _toy_noisy(0.8, 3)]
    for i in range(12):
        rollout(env, collectors[i % 4], seed=1000 + i)
    env.learner.update(200)
    learner = env.learner
    slow, fast = learner.target_discriminators, learner.discriminators
    assert not torch.equal(slow.out_weight, fast.out_weight)  # a copy that lags behind
    stats = compare(env, _toy_expert, {0: _toy_random(7), 1: _toy_misplace}, range(100, 106))
    for stage, (rise_ok, rise_bad, mean_ok, mean_bad) in stats.items():
        # as the default learner's test, with a smaller margin on the means: the estimates
        # the targets bootstrap from are still young after these few updates
        assert rise_ok > rise_bad + 0.05, (stage, stats)
        assert mean_ok > mean_bad + 0.05, (stage, stats)
    path = env.save(tmp_path / "reward.pt", buffers=True)
    resumed = DiscriminatorRewardWrapper(gym.make(TOY, **STATE), seed=5, bootstrap=True)
    resumed.load(path)
    assert torch.equal(resumed.learner.target_discriminators.out_weight, slow.out_weight)
    learner.update(5)
    resumed.learner.update(5)  # the same batches, targets and steps after the resume
    assert torch.equal(resumed.learner.discriminators.out_weight, fast.out_weight)
    # a checkpoint without the copy (bootstrap off) starts it from the discriminators
    plain = DiscriminatorRewardWrapper(gym.make(TOY, **STATE), seed=0)
    plain_path = plain.save(tmp_path / "plain.pt")
    resumed.load(plain_path)
    assert torch.equal(
        resumed.learner.target_discriminators.out_weight, plain.learner.discriminators.out_weight
    )
    with pytest.raises(ValueError, match="bootstrap needs target='progress'"):
        DiscriminatorRewardWrapper(gym.make(TOY, **STATE), bootstrap=True, target="max_stage")


def test_vector_wrapper_matches_single_env_wrapper() -> None:
    kwargs = {"update_every": 30, "gradient_steps": 2, "seed": 4}
    single_env = DiscriminatorRewardWrapper(gym.make(TOY, **STATE), **kwargs)
    single = _run(single_env, 8, 230)
    assert single_env.learner.num_updates == 8
    venv = DiscriminatorRewardVectorWrapper(gym.make_vec(TOY, num_envs=1, **STATE), **kwargs)
    rng = np.random.default_rng(8)
    venv.reset(seed=8)
    rewards, autoreset = [], False
    while len(rewards) < 230:
        # NextStep autoreset: the step after `done` only resets, so it gets no action of ours
        action = np.zeros((1, 3), np.float32) if autoreset else rng.uniform(-1, 1, (1, 3))
        _, reward, term, trunc, info = venv.step(action.astype(np.float32))
        assert info["_learned_reward"][0] == (not autoreset)
        if not autoreset:
            rewards.append(float(reward[0]))
        autoreset = bool(term[0] or trunc[0])
    assert venv.learner.num_updates == 8  # 4 updates after the first episode ended
    assert rewards == single


@pytest.mark.parametrize("mode", ["async", "same_step"])
def test_vector_wrapper_learns_from_every_sub_env(mode: str) -> None:
    if mode == "async":
        venv = gym.make_vec(TOY, num_envs=2, vectorization_mode="async", **STATE)
    else:
        venv = gym.make_vec(TOY, num_envs=2, vector_kwargs={"autoreset_mode": "SameStep"}, **STATE)
    env = DiscriminatorRewardVectorWrapper(venv, update_every=100, gradient_steps=2, seed=0)
    env.reset(seed=0)
    for _ in range(150):
        _, reward, _, _, info = env.step(env.action_space.sample())
        assert reward.shape == (2,) and info["learned_reward"].shape == (2,)
    assert env.learner.online.size == 200  # both sub-envs' first episodes, labelled
    assert env.learner.num_updates > 0
    env.close()


@pytest.mark.parametrize("mode", ["single", "next_step", "same_step"])
def test_a_potential_pays_the_change_of_the_learned_term(toy_demos, mode: str) -> None:
    """With ``shaping="potential"`` each step pays ``r + gamma phi(s') - phi(s)``, where
    ``phi(s)`` is the term the state left was given (a reset's first state included)."""
    space = gym.make(TOY, **STATE).observation_space
    learner = StageRewardLearner(space, 2, demos=toy_demos, shaping="potential",
                                 shaping_discount=0.9, update_every=10**6, seed=0)  # fmt: skip
    learner.update(50)  # trained, and no update while stepping: phi stays one function

    def term(obs: dict, stages: Any) -> np.ndarray:
        return learner.reward({k: np.asarray(obs[k]) for k in learner.keys}, stages)[1]

    rng, seen = np.random.default_rng(0), []
    if mode == "single":
        env = DiscriminatorRewardWrapper(gym.make(TOY, **STATE), learner=learner)
        obs, info = env.reset(seed=0)
        left = term({k: v[None] for k, v in obs.items()}, [info["stage"]])[0]
        for _ in range(250):
            obs, reward, term_, trunc, info = env.step(rng.uniform(-1, 1, 3).astype(np.float32))
            reached = info["learned_reward"]
            assert reward == pytest.approx(info["stage_reward"] + 0.9 * reached - left, abs=1e-9)
            left, seen = reached, [*seen, reached]
            if term_ or trunc:
                obs, info = env.reset()
                left = term({k: v[None] for k, v in obs.items()}, [info["stage"]])[0]
    else:
        kwargs = {"vector_kwargs": {"autoreset_mode": "SameStep"}} if mode == "same_step" else {}
        env = DiscriminatorRewardVectorWrapper(
            gym.make_vec(TOY, num_envs=2, **kwargs, **STATE), learner=learner
        )
        obs, info = env.reset(seed=0)
        left, restarting = term(obs, info["stage"]), np.zeros(2, bool)
        for _ in range(250):
            action = rng.uniform(-1, 1, (2, 3)).astype(np.float32)
            obs, reward, term_, trunc, info = env.step(action)
            done, valid = term_ | trunc, ~restarting
            reached = info["learned_reward"]
            expected = info["stage_reward"] + 0.9 * reached - left
            np.testing.assert_allclose(reward[valid], expected[valid], atol=1e-9)
            seen += list(reached[valid])
            left = np.where(valid, reached, left)
            new_first = restarting | (done if mode == "same_step" else False)
            left = np.where(new_first, term(obs, info["stage"]), left)
            restarting = done if mode == "next_step" else np.zeros(2, bool)
    assert np.abs(seen).max() > 1e-3  # the term is not 0, so the check above has teeth
    env.close()


def test_images_and_a_custom_encoder() -> None:
    env = DiscriminatorRewardWrapper(
        gym.make(TOY, image_size=32), demos="ToyPickPlace", update_every=50, gradient_steps=2
    )
    assert env.learner.keys == ("rgb_hand", "rgb_top", "proprio")
    _run(env, 0, 60)
    assert env.learner.num_updates == 2 and env.learner.trained

    frozen = DiscriminatorRewardWrapper(
        gym.make(TOY, **STATE), encoder=lambda obs: obs["state"].float(), update_every=50
    )
    assert frozen.learner.feature_dim == 10 and not frozen.learner.train_encoder
    _run(frozen, 0, 60)
    module = torch.nn.Sequential(torch.nn.Flatten(), torch.nn.Linear(10, 8))
    trained = DiscriminatorRewardWrapper(
        gym.make(TOY, **STATE),
        encoder=lambda obs, m=module: m(obs["state"]),
        update_every=50,
    )
    assert trained.learner.feature_dim == 8


def test_large_images_are_stored_downsampled_and_scored_alike() -> None:
    env = DiscriminatorRewardWrapper(gym.make(TOY, image_size=80), update_every=100, seed=0)
    _run(env, 0, 100)
    learner = env.learner
    assert learner.online.obs["rgb_top"].shape[1:] == (64, 64, 3)  # 80 px -> 64 px
    obs, _ = env.reset(seed=3)
    raw = {k: v[None] for k, v in obs.items()}
    stored = learner.encoder.preprocess(raw)
    np.testing.assert_array_equal(learner.logits(raw, [0]), learner.logits(stored, [0]))


def test_sb3_env_checker_accepts_the_wrapper() -> None:
    from stable_baselines3.common.env_checker import check_env

    check_env(DiscriminatorRewardWrapper(gym.make(TOY, **STATE), seed=0), warn=False)


def test_bad_input_fails_clearly(toy_demos) -> None:
    with pytest.raises(ValueError, match="reward_mode='stages'"):
        DiscriminatorRewardWrapper(gym.make(TOY, reward_mode="success", **STATE))
    with pytest.raises(ValueError, match="beta must be in"):
        DiscriminatorRewardWrapper(gym.make(TOY, **STATE), beta=0.5)
    with pytest.raises(KeyError, match="rgb_hand"):  # state-only demos for an image env
        DiscriminatorRewardWrapper(gym.make(TOY, image_size=32), demos=toy_demos)
    with pytest.raises(TypeError, match="iterable of episodes"):
        DiscriminatorRewardWrapper(gym.make(TOY, **STATE), demos=3)
    with pytest.raises(TypeError, match="encoder must be"):
        DiscriminatorRewardWrapper(gym.make(TOY, **STATE), encoder=3)
    bad = toy_demos[0]
    bad.observations["state"] = bad.observations["state"][:, :4]
    with pytest.raises(ValueError, match=r"'state' has shape \(100, 4\)"):
        DiscriminatorRewardWrapper(gym.make(TOY, **STATE), demos=[bad])
    with pytest.raises(TypeError, match="StageGym env"):
        DiscriminatorRewardWrapper(gym.make("CartPole-v1"))


def test_a_demo_file_path_is_rendered_like_the_env_and_checked_against_its_task() -> None:
    from stagegym.demos import DemoMismatchError
    from stagegym.demos.manifest import shipped_path

    toy_file = shipped_path("ToyPickPlace")
    env = DiscriminatorRewardWrapper(gym.make(TOY, **STATE), demos=toy_file, seed=0)
    assert env.learner.demos is not None and env.learner.demos.size > 0
    vec = DiscriminatorRewardVectorWrapper(
        gym.make_vec(TOY, num_envs=2, vectorization_mode="sync", **STATE), demos=toy_file
    )
    assert vec.learner.demos.size == env.learner.demos.size
    # another task's file: refused by its header, before anything is rendered
    other = shipped_path("PickPlace")
    with pytest.raises(DemoMismatchError) as err:
        DiscriminatorRewardWrapper(gym.make(TOY, **STATE), demos=other)
    message = str(err.value)
    assert str(other) in message and "'StageGym/PickPlace-v0'" in message
    assert f"'{TOY}'" in message and "3 stages, the env 2" in message


def test_demos_as_mappings_and_shared_learner(toy_demos) -> None:
    episodes = [{"observations": e.observations, "rewards": e.rewards} for e in toy_demos]
    learner = StageRewardLearner(gym.make(TOY, **STATE).observation_space, 2, demos=episodes)
    assert learner.demos is not None and learner.demos.size == toy_demos.total_steps
    a = DiscriminatorRewardWrapper(gym.make(TOY, **STATE), learner=learner)
    b = DiscriminatorRewardWrapper(gym.make(TOY, **STATE), learner=learner)
    _run(a, 0, 100)
    _run(b, 1, 100)
    assert learner.online.size == 200 and a.learner is b.learner


def test_a_config_and_its_keywords_give_the_same_learner(tmp_path) -> None:
    kwargs = {"update_every": 25, "gradient_steps": 3, "seed": 5}
    by_keywords = DiscriminatorRewardWrapper(gym.make(TOY, **STATE), **kwargs)
    config = RewardConfig(**kwargs)
    by_config = DiscriminatorRewardWrapper(gym.make(TOY, **STATE), config=config)
    overridden = DiscriminatorRewardWrapper(
        gym.make(TOY, **STATE), config=RewardConfig(update_every=25, seed=5), gradient_steps=3
    )
    a, b, c = _run(by_keywords, 2, 80), _run(by_config, 2, 80), _run(overridden, 2, 80)
    assert a == b == c and by_config.learner.config == config
    with pytest.raises(TypeError, match="update_evry"):
        DiscriminatorRewardWrapper(gym.make(TOY, **STATE), update_evry=5)
    path = by_config.save(tmp_path / "reward.pt")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["reward.pt"]  # no temporary left
    assert path == tmp_path / "reward.pt"


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_runs_on_cuda(toy_demos) -> None:
    env = DiscriminatorRewardWrapper(
        gym.make(TOY, image_size=32), demos="ToyPickPlace", update_every=50, device="auto"
    )
    assert env.learner.device.type == "cuda"
    _run(env, 0, 120)
    assert env.learner.trained


# --------------------------------------------------------------------------- Meta-World
MW = "StageGym/MetaWorldAssembly-v0"


def _mw_expert() -> Policy:
    from metaworld.policies import SawyerAssemblyV3Policy

    policy = SawyerAssemblyV3Policy()
    # the shipped policy acts on Meta-World's 39-dim observation, our `state` key
    return lambda env, obs: np.clip(policy.get_action(obs["state"]), -1, 1).astype(np.float32)


def _mw_lift_away() -> Policy:
    """Grasp like the expert, then lift the hook straight up and away from the peg."""
    expert = _mw_expert()

    def policy(env: Any, obs: dict) -> np.ndarray:
        if env.evaluate()["hook_grasped"]:
            return np.array([0.0, -1.0, 1.0, 1.0], np.float32)
        return expert(env, obs)

    return policy


def _mw_random(seed: int) -> Policy:
    rng = np.random.default_rng(seed)
    return lambda env, obs: rng.uniform(-1, 1, 4).astype(np.float32)


def _mw_noisy(p: float, seed: int) -> Policy:
    rng = np.random.default_rng(seed)
    expert = _mw_expert()
    return lambda env, obs: (
        rng.uniform(-1, 1, 4).astype(np.float32) if rng.random() < p else expert(env, obs)
    )


@pytest.mark.metaworld
@pytest.mark.slow
def test_metaworld_learned_reward_rises_towards_the_next_stage() -> None:
    plain = gym.make(MW, **STATE)
    demos = [rollout(plain, _mw_expert(), seed) for seed in range(10)]
    assert all(d.success for d in demos)
    env = DiscriminatorRewardWrapper(
        gym.make(MW, **STATE), demos=demos, update_every=100, gradient_steps=10, seed=0
    )
    collectors = [_mw_random(1), _mw_lift_away(), _mw_noisy(0.5, 2), _mw_noisy(0.8, 3)]
    for i in range(12):
        rollout(env, collectors[i % 4], seed=1000 + i)
    env.learner.update(200)
    stats = compare(env, _mw_expert(), {0: _mw_random(7), 1: _mw_lift_away()}, range(100, 104))
    print("Meta-World assembly (rise ok, rise failed, mean ok, mean failed) per stage:", stats)
    for stage, (rise_ok, rise_bad, mean_ok, mean_bad) in stats.items():
        assert rise_ok > rise_bad + 0.05, (stage, stats)
        assert mean_ok > mean_bad + 0.1, (stage, stats)


@pytest.mark.metaworld
@pytest.mark.slow
def test_sb3_sac_trains_through_the_wrapper_on_metaworld() -> None:
    from stable_baselines3 import SAC

    plain = gym.make(MW, **STATE)
    demos = [rollout(plain, _mw_expert(), seed) for seed in range(3)]
    env = DiscriminatorRewardWrapper(
        gym.make(MW, **STATE), demos=demos, update_every=200, gradient_steps=10, seed=0
    )
    model = SAC(
        "MultiInputPolicy",
        env,
        learning_starts=200,
        batch_size=64,
        buffer_size=5_000,
        policy_kwargs={"net_arch": [64, 64]},
        seed=0,
        device="cpu",
    )
    model.learn(total_timesteps=1_000)
    assert env.learner.num_updates == 5 * 10
    assert np.isfinite(env.learner.last_stats["loss"])
    assert stagegym.get_spec(MW).num_stages == env.unwrapped.num_stages


@pytest.mark.parametrize("compact", [True, False])
def test_a_demo_file_with_no_episodes_is_refused_naming_it(empty_demo_file, tmp_path, compact):
    """It was taken silently: a reward learned from no demos."""
    path = empty_demo_file(compact=compact)
    with pytest.raises(ValueError, match="holds no episodes") as info:
        DiscriminatorRewardWrapper(gym.make(TOY, **STATE), demos=path)
    assert str(info.value) == f"{path}: holds no episodes, no demonstrations to learn from"
    assert not (tmp_path / "cache").exists()  # refused before anything was rendered
