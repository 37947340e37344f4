"""Observation modes as ManiSkill names them: ``"rgb"``, ``"state"`` (no cameras, nothing
rendered) and ``"rgb+state"``, and demo files recorded in them. All on the built-in task."""

from __future__ import annotations

import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import stagegym  # noqa: F401 - registers the ids
from stagegym.core import OBS_MODES
from stagegym.demos import DemoDataset, RecordDemos
from stagegym.demos.replay import replay_kwargs
from stagegym.envs.toy import ToyPickPlace, toy_expert_action
from stagegym.reward.cli import plot_env_kwargs

TOY = "StageGym/ToyPickPlace-v0"
IMAGES = {"rgb_top", "rgb_hand"}
KEYS = {
    "rgb": IMAGES | {"proprio"},
    "state": {"proprio", "state"},
    "rgb+state": IMAGES | {"proprio", "state"},
}


@pytest.fixture
def render_calls(monkeypatch) -> list[int]:
    """One entry per call of the toy task's camera hook."""
    calls: list[int] = []
    draw = ToyPickPlace._sim_render_cameras

    def counting(self):
        calls.append(1)
        return draw(self)

    monkeypatch.setattr(ToyPickPlace, "_sim_render_cameras", counting)
    return calls


@pytest.mark.parametrize("mode", OBS_MODES)
def test_each_mode_observes_its_keys_and_renders_only_with_cameras(mode, render_calls) -> None:
    env = gym.make(TOY, obs_mode=mode)
    assert set(env.observation_space.spaces) == KEYS[mode]
    obs, _ = env.reset(seed=0)
    obs, *_ = env.step(np.zeros(3, np.float32))
    assert set(obs) == KEYS[mode] and env.observation_space.contains(obs)
    assert env.unwrapped.obs_mode == mode
    assert env.unwrapped.observes_state == ("state" in KEYS[mode])
    assert env.unwrapped.cameras == (() if mode == "state" else ("top", "hand"))
    assert len(render_calls) == (0 if mode == "state" else 2)


@pytest.mark.parametrize("mode", OBS_MODES)
def test_check_env_in_every_mode(mode) -> None:
    check_env(gym.make(TOY, obs_mode=mode).unwrapped)


def test_state_with_cameras_is_refused() -> None:
    with pytest.raises(ValueError, match=r"obs_mode='state' observes no camera.*'rgb\+state'"):
        gym.make(TOY, obs_mode="state", cameras=("hand",))
    for kwargs in ({"obs_mode": "state"}, {"obs_mode": "state", "cameras": ()}):
        gym.make(TOY, **kwargs).reset(seed=0)


@pytest.mark.parametrize("mode", ["rgb", "rgb+state"])
def test_image_modes_without_cameras_are_refused(mode) -> None:
    message = re.escape(
        f"obs_mode='{mode}' with cameras=() has no observation images; use obs_mode='state'"
    )
    with pytest.raises(ValueError, match=message):
        gym.make(TOY, obs_mode=mode, cameras=())


def test_unknown_mode_lists_the_modes() -> None:
    with pytest.raises(
        ValueError, match=r"obs_mode must be one of \('rgb', 'state', 'rgb\+state'\)"
    ):
        gym.make(TOY, obs_mode="pixels")


def test_render_mode_still_draws_in_the_state_mode(render_calls) -> None:
    env = gym.make(TOY, obs_mode="state", render_mode="rgb_array")
    env.reset(seed=0)
    assert env.render().shape == (64, 64, 3) and not render_calls


# --------------------------------------------------------------------------- demo files
def _record(path: Path, env: gym.Env, env_kwargs: dict | None = None) -> Path:
    recorder = RecordDemos(env, path, source="expert", env_kwargs=env_kwargs)
    recorder.reset(seed=3)
    done = False
    while not done:
        _, _, terminated, truncated, _ = recorder.step(toy_expert_action(recorder.unwrapped))
        done = terminated or truncated
    recorder.close()
    return path


def test_a_state_file_stays_state(tmp_path) -> None:
    path = _record(tmp_path / "state.hdf5", gym.make(TOY, obs_mode="state"))
    assert DemoDataset(path).env_kwargs == {"obs_mode": "state"}


@pytest.mark.parametrize(
    ("recorded", "overrides", "expected"),
    [
        ({"obs_mode": "state", "cameras": []}, {}, {"obs_mode": "rgb"}),
        ({"obs_mode": "state", "cameras": []}, {"obs_mode": "state"}, {"obs_mode": "state"}),
        (
            {"obs_mode": "state", "cameras": []},
            {"obs_mode": "rgb+state"},
            {"obs_mode": "rgb+state"},
        ),
        (
            {"obs_mode": "rgb+state", "cameras": ["top"]},
            {"obs_mode": "state"},
            {"obs_mode": "state"},
        ),
        (
            {"obs_mode": "rgb+state", "cameras": ["top"]},
            {"cameras": []},
            {"obs_mode": "state", "cameras": []},
        ),
        # `stagegym demos render COMPACT --cameras top`: today's vocabulary, not "state"
        (
            {"obs_mode": "state", "cameras": []},
            {"cameras": ["top"]},
            {"obs_mode": "rgb", "cameras": ["top"]},
        ),
    ],
)
def test_replay_kwargs_in_each_mode(recorded, overrides, expected) -> None:
    kwargs = replay_kwargs(recorded, overrides)
    assert kwargs == expected
    gym.make(TOY, **kwargs)


@pytest.mark.parametrize(
    ("expert_kwargs", "mode", "expected"),
    [
        ({}, "rgb", {"obs_mode": "rgb"}),
        ({"obs_mode": "state", "cameras": ()}, "rgb", {"obs_mode": "rgb+state"}),
        ({}, "state", {"obs_mode": "state", "cameras": ()}),
    ],
)
def test_reward_plot_env_in_each_mode(expert_kwargs, mode, expected) -> None:
    assert plot_env_kwargs(expert_kwargs, mode) == expected


def test_a_state_only_expert_still_films_the_cameras(tmp_path, monkeypatch) -> None:
    import imageio.v2 as imageio

    from stagegym.experts.toy import ToyExpert
    from stagegym.rollout import rollout

    monkeypatch.setattr(ToyExpert, "env_kwargs", {"obs_mode": "state", "cameras": ()})
    out = tmp_path / "toy.mp4"
    (summary,) = rollout("ToyPickPlace", out=out, progress=False)
    assert summary["success"]
    reader = imageio.get_reader(out)
    assert sum(1 for _ in reader) == 101  # one frame per observation, cameras drawn
    reader.close()


def test_demos_generated_with_images_from_a_state_only_expert(tmp_path, monkeypatch) -> None:
    from stagegym.demos.generate import generate
    from stagegym.experts.toy import ToyExpert

    monkeypatch.setattr(ToyExpert, "env_kwargs", {"obs_mode": "state", "cameras": ()})
    out = tmp_path / "toy.hdf5"
    generate("ToyPickPlace", 1, out=out, images=True, progress=False)
    ds = DemoDataset(out)
    assert ds.env_kwargs == {"obs_mode": "rgb+state"}
    assert set(ds[0].observations) == KEYS["rgb+state"]
