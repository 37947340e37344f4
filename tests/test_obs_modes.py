"""Observation modes as ManiSkill names them: ``"rgb"``, ``"state"`` (no cameras, nothing
rendered) and ``"rgb+state"``; the old ``obs_mode="state"`` with cameras (deprecated), and
demo files recorded with it. All on the built-in task."""

from __future__ import annotations

import re
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import stagegym  # noqa: F401 - registers the ids
from stagegym.core import OBS_MODES, upgrade_obs_mode
from stagegym.demos import DemoDataset, RecordDemos
from stagegym.demos.replay import render_file, replay_kwargs
from stagegym.envs.toy import ToyPickPlace, toy_expert_action
from stagegym.errors import StageGymDeprecationWarning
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


def test_state_with_cameras_is_deprecated_and_means_rgb_plus_state(render_calls) -> None:
    with pytest.warns(StageGymDeprecationWarning, match=r"use obs_mode='rgb\+state'") as caught:
        env = gym.make(TOY, obs_mode="state", cameras=("hand",))
    assert len(caught) == 1
    assert caught[0].filename == __file__  # attributed to the caller, not to gym.make
    assert isinstance(caught[0].message, DeprecationWarning)
    assert env.unwrapped.obs_mode == "rgb+state"
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"rgb_hand", "proprio", "state"} and len(render_calls) == 1


def test_the_new_spellings_do_not_warn() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error", StageGymDeprecationWarning)
        for kwargs in (
            {"obs_mode": "state"},
            {"obs_mode": "state", "cameras": ()},
            {"obs_mode": "rgb+state", "cameras": ["top"]},
            {"obs_mode": "rgb"},
        ):
            gym.make(TOY, **kwargs).reset(seed=0)


def test_the_deprecation_is_shown_under_default_warning_filters() -> None:
    # Python hides DeprecationWarning outside __main__ unless a filter shows it
    code = (
        "import gymnasium as gym, stagegym\n"
        "def user_code():\n"
        "    gym.make('StageGym/ToyPickPlace-v0', obs_mode='state', cameras=['top'])\n"
        "user_code()\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    assert "StageGymDeprecationWarning" in done.stderr and "rgb+state" in done.stderr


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


def test_a_file_recorded_with_the_old_spelling_reads_as_rgb_plus_state(tmp_path) -> None:
    # what StageGym wrote for gym.make(TOY, obs_mode="state"): images + state, kwargs "state"
    old = _record(tmp_path / "old.hdf5", gym.make(TOY, obs_mode="rgb+state"), {"obs_mode": "state"})
    ds = DemoDataset(old)
    assert ds.env_kwargs == {"obs_mode": "rgb+state"}
    with warnings.catch_warnings():
        warnings.simplefilter("error", StageGymDeprecationWarning)
        env = ds.make_env()
        ds.validate(env)
        out = render_file(old, tmp_path / "small.hdf5", {"image_size": 32}, progress=False)
    rendered = DemoDataset(out)
    assert rendered.env_kwargs == {"obs_mode": "rgb+state", "image_size": 32}
    assert set(rendered[0].observations) == KEYS["rgb+state"]
    assert rendered[0].observations["rgb_top"].shape[1:] == (32, 32, 3)
    np.testing.assert_array_equal(rendered[0].actions, ds[0].actions)


def test_a_state_file_stays_state(tmp_path) -> None:
    path = _record(tmp_path / "state.hdf5", gym.make(TOY, obs_mode="state"))
    assert DemoDataset(path).env_kwargs == {"obs_mode": "state"}
    assert upgrade_obs_mode({"obs_mode": "state"}, has_images=False) == {"obs_mode": "state"}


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
        (
            {"obs_mode": "state", "cameras": []},
            {"cameras": ["top"], "obs_mode": "state"},
            {"obs_mode": "rgb+state", "cameras": ["top"]},
        ),
        (
            {"obs_mode": "state", "cameras": ["top"]},
            {"image_size": 32},
            {"obs_mode": "rgb+state", "cameras": ["top"], "image_size": 32},
        ),
    ],
)
def test_replay_kwargs_in_each_mode(recorded, overrides, expected) -> None:
    kwargs = replay_kwargs(recorded, overrides)
    assert kwargs == expected
    with warnings.catch_warnings():
        warnings.simplefilter("error", StageGymDeprecationWarning)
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
    with warnings.catch_warnings():
        warnings.simplefilter("error", StageGymDeprecationWarning)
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
    with warnings.catch_warnings():
        warnings.simplefilter("error", StageGymDeprecationWarning)
        generate("ToyPickPlace", 1, out=out, images=True, progress=False)
    ds = DemoDataset(out)
    assert ds.env_kwargs == {"obs_mode": "rgb+state"}
    assert set(ds[0].observations) == KEYS["rgb+state"]
