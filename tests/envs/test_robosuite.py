"""robosuite backend: contract, determinism, success reachable by driving the sim state,
horizon handling, exact state. State observations; one env per task for the module."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from stagegym.specs import TASKS

pytestmark = pytest.mark.robosuite

_IDS = [spec.id for spec in TASKS.values() if spec.backend == "robosuite"]


@pytest.fixture(scope="module")
def envs():
    made = {i: gym.make(i, obs_mode="state") for i in _IDS}
    yield made
    for env in made.values():
        env.close()


@pytest.mark.parametrize("task_id", _IDS)
def test_check_env_and_spaces(envs, task_id):
    env = envs[task_id]
    check_env(env.unwrapped, skip_render_check=True)
    assert env.observation_space["proprio"].shape == (9,)
    assert env.unwrapped.num_stages == 1
    obs, info = env.reset(seed=0)
    rs = env.unwrapped.sim_env
    raw = rs._get_observations(force_update=True)
    expected = np.concatenate([raw["robot0_eef_pos"], raw["robot0_eef_quat"],
                               raw["robot0_gripper_qpos"]])  # fmt: skip
    np.testing.assert_allclose(obs["proprio"], expected, rtol=1e-6)
    assert info["stage_flags"] == {"success": False}


@pytest.mark.parametrize("task_id", _IDS)
def test_reset_is_deterministic_and_varies_with_seed(envs, task_id):
    env = envs[task_id]
    a, _ = env.reset(seed=5)
    b, _ = env.reset(seed=6)
    c, _ = env.reset(seed=5)
    assert a["state"].tobytes() == c["state"].tobytes()
    assert a["state"].tobytes() != b["state"].tobytes()
    # a second instance, whose construction-time reset came from another history, agrees too
    other = gym.make(task_id, obs_mode="state", cameras=())
    d, _ = other.reset(seed=5)
    assert a["state"].tobytes() == d["state"].tobytes()
    other.close()


def _drive_to_success(task_id: str, rs) -> None:
    """Put the simulator in a success state through robosuite's own handles."""
    sim = rs.sim
    if task_id.endswith("Lift-v0"):
        pose = sim.data.get_joint_qpos(rs.cube.joints[0]).copy()
        pose[2] = rs.table_offset[2] + 0.15
        sim.data.set_joint_qpos(rs.cube.joints[0], pose)
    elif task_id.endswith("Door-v0"):
        sim.data.qpos[rs.hinge_qpos_addr] = 0.6
    elif task_id.endswith("PickPlaceCan-v0"):
        can = rs.objects[rs.object_id]
        pose = sim.data.get_joint_qpos(can.joints[0]).copy()
        pose[:2] = rs.target_bin_placements[rs.object_id][:2]
        pose[2] = rs.bin2_pos[2] + 0.05
        sim.data.set_joint_qpos(can.joints[0], pose)
    elif task_id.endswith("Stack-v0"):
        b = sim.data.body_xpos[rs.cubeB_body_id].copy()
        pose = sim.data.get_joint_qpos(rs.cubeA.joints[0]).copy()
        pose[:3] = b + np.array([0, 0, rs.cubeB.size[2] + rs.cubeA.size[2] - 1e-3])  # on B
        pose[3:] = sim.data.body_xquat[rs.cubeB_body_id]
        sim.data.set_joint_qpos(rs.cubeA.joints[0], pose)
    sim.forward()


@pytest.mark.parametrize("task_id", _IDS)
def test_success_reachable_by_driving_sim_state(envs, task_id):
    env = envs[task_id]
    raw = env.unwrapped
    _, info = env.reset(seed=2)
    assert not info["success"]
    _drive_to_success(task_id, raw.sim_env)
    assert raw.evaluate() == {"success": True}
    _, reward, terminated, truncated, info = env.step(np.zeros(7, np.float32))
    assert info["success"] and reward == 1.0 and info["stage"] == 1 and info["max_stage"] == 1
    assert not terminated and not truncated
    env.reset(seed=2)
    assert env.unwrapped.evaluate() == {"success": False}


def test_horizon_is_truncation_never_termination(envs):
    env = envs["StageGym/RobosuiteDoor-v0"]
    env.reset(seed=0)
    for t in range(1, 101):
        _, _, terminated, truncated, _ = env.step(np.zeros(7, np.float32))
        assert not terminated and truncated == (t == 100)
    env.reset(seed=1)  # robosuite's own `done` is off: the next episode steps normally
    assert env.step(np.zeros(7, np.float32))[3] is False


def test_terminate_on_success():
    env = gym.make("StageGym/RobosuiteLift-v0", obs_mode="state", cameras=(),
                   terminate_on_success=True)  # fmt: skip
    try:
        env.reset(seed=0)
        _drive_to_success("StageGym/RobosuiteLift-v0", env.unwrapped.sim_env)
        assert env.step(np.zeros(7, np.float32))[2] is True
    finally:
        env.close()


@pytest.mark.parametrize("task_id", ["StageGym/RobosuiteDoor-v0", "StageGym/RobosuiteStack-v0"])
def test_sim_state_restores_exactly(envs, task_id):
    env = envs[task_id]
    raw = env.unwrapped
    actions = np.random.default_rng(0).uniform(-1, 1, (10, 7)).astype(np.float32)
    env.reset(seed=1)
    for a in actions[:3]:
        env.step(a)
    saved = raw.get_sim_state()
    first = [env.step(a)[0]["state"] for a in actions[3:]]
    env.reset(seed=50)  # another episode: other object and fixture poses
    raw.set_sim_state(saved)
    second = [env.step(a)[0]["state"] for a in actions[3:]]
    for x, y in zip(first, second, strict=True):
        assert x.tobytes() == y.tobytes()


def test_dense_reward_is_robosuites(envs):
    env = gym.make("StageGym/RobosuiteLift-v0", obs_mode="state", cameras=(),
                   reward_mode="dense")  # fmt: skip
    try:
        env.reset(seed=0)
        rewards = [env.step(np.array([0, 0, -1, 0, 0, 0, -1], np.float32))[1] for _ in range(4)]
        rs = env.unwrapped.sim_env
        assert rewards[-1] == pytest.approx(rs.reward(np.zeros(7)))
        assert 0.0 < rewards[-1] < 1.0 and len(set(rewards)) > 1  # shaped reaching reward
    finally:
        env.close()


def test_lean_step_matches_robosuites_own_step(envs):
    """Our step skips robosuite's per-substep observable sampling (we recompute the
    observables from the final state); on PickPlaceCan, whose can-to-gripper sensor reads
    the can pose from the shared cache, observations, rewards and states stay identical."""
    task_id = "StageGym/RobosuitePickPlaceCan-v0"
    lean = envs[task_id]
    own = gym.make(task_id, obs_mode="state", cameras=())
    try:
        for name in ("_update_observables", "_get_observations", "_pre_action"):
            delattr(own.unwrapped.sim_env, name)  # back to robosuite's own methods
        a, b = lean.reset(seed=8)[0], own.reset(seed=8)[0]
        actions = np.random.default_rng(1).uniform(-1, 1, (12, 7)).astype(np.float32)
        for action in actions:
            assert all(a[k].tobytes() == b[k].tobytes() for k in a)
            a, ra, *_ = lean.step(action)
            b, rb, *_ = own.step(action)
            assert ra == rb
            assert lean.unwrapped.sim_env.reward() == own.unwrapped.sim_env.reward()
        assert lean.unwrapped.get_sim_state().tobytes() == own.unwrapped.get_sim_state().tobytes()
    finally:
        own.close()
