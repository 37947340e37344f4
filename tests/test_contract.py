"""The step contract on every registered id: one env per id, every contract check on it.

Simulator tasks carry their backend's marker (CI runs them all, ``STAGEGYM_REQUIRE_ALL=1``).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from stagegym.specs import TASKS, TaskSpec

_MARKS = {"maniskill": pytest.mark.maniskill, "metaworld": pytest.mark.metaworld,
          "robosuite": pytest.mark.robosuite, "robotics": pytest.mark.robotics}  # fmt: skip


def _params() -> list:
    return [
        pytest.param(
            spec, id=spec.name, marks=[_MARKS[spec.backend]] if spec.backend in _MARKS else []
        )
        for spec in TASKS.values()
    ]


@pytest.mark.parametrize("spec", _params())
def test_step_contract(spec: TaskSpec) -> None:
    env = gym.make(spec.id)
    try:
        raw = env.unwrapped
        check_env(raw, skip_render_check=True)

        space = env.observation_space
        assert {f"rgb_{c}" for c in spec.cameras} | {"proprio"} <= set(space.spaces)
        for cam in spec.cameras:
            assert space[f"rgb_{cam}"].shape == (spec.image_size, spec.image_size, 3)
            assert space[f"rgb_{cam}"].dtype == np.uint8
        assert env.action_space == gym.spaces.Box(-1, 1, (spec.action_dim,), np.float32)
        assert raw.num_stages == spec.num_stages

        obs_a, info = env.reset(seed=11)
        obs_b, _ = env.reset(seed=11)
        for key in obs_a:
            assert obs_a[key].tobytes() == obs_b[key].tobytes(), f"{key} differs on reset(seed)"
        assert space.contains(obs_a)
        assert {"stage", "success", "max_stage", "stage_flags"} <= set(info)
        assert set(info["stage_flags"]) == set(spec.stage_names)

        env.action_space.seed(0)
        for _ in range(3):
            obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
            assert 0 <= reward <= spec.num_stages and reward == info["stage"]
            assert not terminated and not truncated
            assert space.contains(obs)

        with pytest.raises(ValueError, match="shape"):
            env.step(np.zeros(spec.action_dim + 1, np.float32))
        with pytest.raises(ValueError, match="NaN"):
            env.step(np.full(spec.action_dim, np.nan, np.float32))
    finally:
        env.close()
