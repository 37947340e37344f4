"""Meta-World backend: contract, determinism, stages reachable, the grasp flag, exact state.

State observations throughout (images are tested in test_mujoco_rendering.py); one env per
task for the whole module.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from stagegym.specs import TASKS

pytestmark = pytest.mark.metaworld

_IDS = [spec.id for spec in TASKS.values() if spec.backend == "metaworld"]
#: a seed on which the shipped policy succeeds, per task (reachability must not be luck)
_SEED = 0


@pytest.fixture(scope="module")
def envs():
    made = {i: gym.make(i, obs_mode="state") for i in _IDS}
    yield made
    for env in made.values():
        env.close()


def _expert(task_id):
    from stagegym.experts import get_expert

    return get_expert(task_id)


def _rollout(env, expert, seed, steps=100):
    obs, info = env.reset(seed=seed)
    expert.reset(env.unwrapped)
    infos = [info]
    for _ in range(steps):
        obs, reward, *_, info = env.step(expert.act(env.unwrapped, obs))
        assert reward == info["stage"]
        infos.append(info)
    return infos


@pytest.mark.parametrize("task_id", _IDS)
def test_check_env_and_spaces(envs, task_id):
    env = envs[task_id]
    check_env(env.unwrapped, skip_render_check=True)
    assert env.observation_space["proprio"].shape == (4,)
    assert env.observation_space["state"].shape == (39,)
    assert set(env.observation_space.spaces) == {"proprio", "state"}  # no goal key
    obs, _ = env.reset(seed=3)
    np.testing.assert_array_equal(obs["proprio"], obs["state"][:4])


@pytest.mark.parametrize("task_id", _IDS)
def test_reset_is_deterministic_and_varies_with_seed(envs, task_id):
    env = envs[task_id]
    a, _ = env.reset(seed=5)
    b, _ = env.reset(seed=6)
    c, _ = env.reset(seed=5)
    assert a["state"].tobytes() == c["state"].tobytes()
    assert a["state"].tobytes() != b["state"].tobytes()  # object/goal drawn from the seed


@pytest.mark.parametrize("task_id", _IDS)
def test_shipped_policy_reaches_every_stage(envs, task_id):
    env = envs[task_id]
    infos = _rollout(env, _expert(task_id), seed=_SEED)
    grasp = TASKS[task_id].stage_names[0]
    first_grasp = next(t for t, i in enumerate(infos) if i["stage_flags"][grasp])
    first_success = next(t for t, i in enumerate(infos) if i["success"])
    assert 0 < first_grasp <= first_success
    assert infos[0]["stage"] == 0
    last = infos[-1]
    assert last["max_stage"] == 2 and last["success"] and last["stage"] == 2
    assert {"stage", "success", "max_stage", "stage_flags", "is_success", "seed"} <= set(last)


def test_grasp_flag_is_right_where_metaworld_misses_it(envs):
    """Peg-insert-side: whenever the peg is carried (clearly off the table, which only a
    grasp can do), our flag holds; Meta-World's grasp_success misses most of those steps.
    With the hand well away from the peg the flag never holds."""
    task_id = "StageGym/MetaWorldPegInsertSide-v0"
    env = envs[task_id]
    raw = env.unwrapped
    expert = _expert(task_id)
    carried = ours = theirs = far = far_flagged = 0
    for seed in range(3):
        obs, info = env.reset(seed=seed)
        rest_z = raw.sim_observation[6]
        for _ in range(70):
            obs, _, _, _, info = env.step(expert.act(raw, obs))
            state = raw.sim_observation
            if state[6] > rest_z + 0.03 and not info["success"]:
                carried += 1
                ours += info["stage_flags"]["peg_grasped"]
                theirs += bool(raw._mw_info["grasp_success"])
            if np.linalg.norm(state[:3] - state[4:7]) > 0.08:
                far += 1
                far_flagged += info["stage_flags"]["peg_grasped"]
    assert carried > 30 and far > 10
    assert ours == carried
    assert theirs < 0.5 * carried
    assert far_flagged == 0


def test_success_can_drop_but_max_stage_stays(envs):
    env = envs["StageGym/MetaWorldPickPlace-v0"]
    # a goal high in the air, so that a dropped puck falls out of success range
    seed = next(s for s in range(50) if env.reset(seed=s)[0]["state"][-1] > 0.2)
    infos = _rollout(env, _expert("StageGym/MetaWorldPickPlace-v0"), seed=seed, steps=60)
    assert infos[-1]["success"]
    for _ in range(15):  # open the gripper and let the puck fall away from the goal in the air
        *_, info = env.step(np.array([0, 0, 0, -1], np.float32))
    assert not info["success"] and info["stage"] < 2 and info["max_stage"] == 2


def test_metaworld_path_limit_never_truncates(envs):
    env = envs["StageGym/MetaWorldAssembly-v0"]
    env.reset(seed=0)
    raw = env.unwrapped
    for t in range(1, 301):  # 600 Meta-World steps, past its max_path_length of 500
        _, _, terminated, truncated, _ = raw.step(np.zeros(4, np.float32))
        assert not terminated
        assert truncated == (t >= 100)
    assert raw.sim_env.curr_path_length == 600


@pytest.mark.parametrize("task_id", _IDS[:2])
def test_sim_state_restores_exactly(envs, task_id):
    env = envs[task_id]
    raw = env.unwrapped
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (12, 4)).astype(np.float32)
    env.reset(seed=1)
    for a in actions[:4]:
        env.step(a)
    saved = raw.get_sim_state()
    assert saved.dtype == np.float64 and saved.ndim == 1
    first = [env.step(a)[0]["state"] for a in actions[4:]]
    env.reset(seed=99)  # another episode: other box/peg/goal positions in the model
    raw.set_sim_state(saved)
    second = [env.step(a)[0]["state"] for a in actions[4:]]
    for x, y in zip(first, second, strict=True):
        assert x.tobytes() == y.tobytes()
    with pytest.raises(ValueError, match="shape"):
        raw.set_sim_state(saved[:-1])


def test_dense_reward_is_metaworlds(envs):
    env = gym.make("StageGym/MetaWorldPickPlace-v0", obs_mode="state", cameras=(),
                   reward_mode="dense")  # fmt: skip
    try:
        env.reset(seed=0)
        rewards = [env.step(np.array([0, 0, -1, 1], np.float32))[1] for _ in range(5)]
        assert all(0.0 <= r <= 10.0 for r in rewards) and len(set(rewards)) > 1
        assert rewards[-1] == pytest.approx(env.unwrapped._mw_reward)
    finally:
        env.close()


@pytest.mark.parametrize("task_id", _IDS)
def test_stage_progress_nears_zero_through_the_expert_s_stages(envs, task_id):
    env = envs[task_id]
    obs, info = env.reset(seed=_SEED)
    expert = _expert(task_id)
    expert.reset(env.unwrapped)
    by_stage = {0: [env.unwrapped.stage_progress()]}
    for _ in range(100):
        obs, *_, info = env.step(expert.act(env.unwrapped, obs))
        by_stage.setdefault(info["stage"], []).append(env.unwrapped.stage_progress())
    assert by_stage[0][-1] > by_stage[0][0], by_stage[0]  # the hand nears the object
    if env.unwrapped.reports_obj_to_target:  # then the object its target
        assert by_stage[1][-1] > by_stage[1][0], by_stage[1]
    else:
        assert set(by_stage[1]) == {None}
    assert set(by_stage[2]) == {0.0}  # at success
