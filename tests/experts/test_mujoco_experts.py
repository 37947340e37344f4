"""Meta-World, robosuite and Gymnasium-Robotics experts: registered, and succeeding on our
tasks (small N here; the 50-episode rates come from benchmarks/bench_experts_mujoco.py)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from stagegym.experts import Expert, get_expert
from stagegym.specs import TASKS


def _episode(task_id: str, seed: int) -> dict:
    env = gym.make(task_id, obs_mode="state", cameras=())
    expert = get_expert(task_id)
    assert isinstance(expert, Expert)
    try:
        obs, info = env.reset(seed=seed)
        expert.reset(env.unwrapped)
        for _ in range(env.unwrapped.horizon):
            action = expert.act(env.unwrapped, obs)
            assert env.action_space.contains(action)
            obs, _, _, _, info = env.step(action)
        return info
    finally:
        env.close()


@pytest.mark.metaworld
@pytest.mark.parametrize(
    "task_id", [s.id for s in TASKS.values() if s.backend == "metaworld"][2:4]
)  # the stick tasks: the two the adaptation (hold on success, pulling phase) is for
def test_metaworld_expert_ends_in_success(task_id):
    info = _episode(task_id, seed=7)
    assert info["success"] and info["max_stage"] == 2


@pytest.mark.robosuite
@pytest.mark.parametrize(
    "task_id",
    [
        "StageGym/RobosuiteLift-v0",
        "StageGym/RobosuiteStack-v0",
        "StageGym/RobosuitePickPlaceCan-v0",
    ],
)
def test_robosuite_expert_ends_in_success(task_id):
    info = _episode(task_id, seed=4)
    assert info["success"] and info["max_stage"] == 1


@pytest.mark.robotics
def test_fetch_expert_ends_in_success_holding_the_block():
    info = _episode("StageGym/FetchPickAndPlace-v0", seed=4)
    assert info["success"] and info["max_stage"] == 3


def test_osc_action_points_at_the_target():
    from stagegym.experts.robosuite import osc_action

    yaw = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # 90 deg about z
    action = osc_action(np.zeros(3), np.eye(3), np.array([0.0, -0.5, 0.0]), yaw, -1.0)
    np.testing.assert_allclose(action, [0, -1, 0, 0, 0, 1, -1], atol=1e-6)
    # in a base frame turned 90 degrees, the same world motion is along the base's +x
    action = osc_action(np.zeros(3), np.eye(3), np.array([0.0, 0.02, 0.0]), np.eye(3), 1.0,
                        base_rot=yaw)  # fmt: skip
    np.testing.assert_allclose(action[:3], [0.4, 0, 0], atol=1e-6)
