"""Replay at another image size / camera set, reward checks, the render cache."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import warnings

import gymnasium as gym
import h5py
import numpy as np
import pytest

from stagegym.demos import load, render_file, replay_episode
from stagegym.demos.generate import verify_replay
from stagegym.demos.replay import cache_dir, cached_render, stage_shift

from .helpers import TOY


def test_replay_at_another_size_and_camera_set(toy_file):
    ds = load(toy_file)
    env = gym.make(TOY, image_size=32, cameras=["hand"])
    for episode in ds:
        result = replay_episode(env, episode)
        fresh, _ = gym.make(TOY, image_size=32, cameras=["hand"]).reset(seed=episode.seed)
        obs = result.episode.observations
        assert sorted(obs) == ["proprio", "rgb_hand"]
        assert obs["rgb_hand"].shape == (101, 32, 32, 3)
        np.testing.assert_array_equal(obs["rgb_hand"][0], fresh["rgb_hand"])
        np.testing.assert_array_equal(obs["proprio"], episode.observations["proprio"])
        assert result.rewards_match and result.resyncs == 0
        assert result.initial_state_error == 0.0 and result.max_state_error == 0.0


def test_replay_same_settings_reproduces_images(toy_file):
    episode = load(toy_file)[0]
    result = replay_episode(gym.make(TOY), episode, mode="actions")
    for key, value in episode.observations.items():
        np.testing.assert_array_equal(result.episode.observations[key], value)


def test_replay_restores_drifting_states(toy_file):
    episode = load(toy_file)[1]
    episode.states = episode.states.copy()
    episode.states[50:, 5:7] += 0.2  # the block "drifted" in the recording from step 50 on
    result = replay_episode(gym.make(TOY, obs_mode="state", cameras=()), episode)
    assert result.resyncs >= 1 and result.max_state_error == pytest.approx(0.2)
    np.testing.assert_allclose(
        result.episode.observations["state"][60, 5:7], episode.states[60, 5:7], atol=1e-6
    )
    open_loop = replay_episode(gym.make(TOY, obs_mode="state", cameras=()), episode, mode="actions")
    assert open_loop.resyncs == 0


def test_replay_detects_reward_mismatch(toy_file):
    episode = load(toy_file)[0]
    episode.rewards = episode.rewards.copy()
    episode.rewards[10:13] += 1
    result = replay_episode(gym.make(TOY), episode)
    assert result.reward_mismatches == 3 and not result.rewards_match


def test_replay_mode_errors(toy_file):
    episode = load(toy_file)[0]
    episode.states = None
    with pytest.raises(ValueError, match="needs an episode recorded with states"):
        replay_episode(gym.make(TOY), episode, mode="states")
    with pytest.raises(ValueError, match="mode must be"):
        replay_episode(gym.make(TOY), episode, mode="fast")


def test_render_file_and_validate(toy_compact, tmp_path):
    out = render_file(toy_compact, tmp_path / "r.hdf5", {"image_size": 48}, progress=False)
    ds = load(out)
    assert ds.env_kwargs == {"obs_mode": "rgb", "image_size": 48}
    ds.validate(gym.make(TOY, image_size=48))
    assert ds[0].observations["rgb_top"].shape == (101, 48, 48, 3)
    np.testing.assert_array_equal(ds[1].actions, load(toy_compact)[1].actions)


def test_cached_render_is_reused(toy_compact):
    first = cached_render(toy_compact, {"image_size": 24}, progress=False)
    assert first.parent == cache_dir() / "demos"
    stamp = first.stat().st_mtime_ns
    again = load(toy_compact, image_size=24)
    assert again.path == first and first.stat().st_mtime_ns == stamp
    assert cached_render(toy_compact, {"image_size": 16}, progress=False) != first


def test_a_truncated_render_cache_entry_is_rendered_again(toy_compact):
    """It was trusted for good: every later load refused the cache's file, naming it."""
    cached = load(toy_compact, image_size=16)
    path, episodes = cached.path, len(cached)
    cached.close()
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])  # a copy of the cache that ran out of room, say
    with pytest.warns(RuntimeWarning, match=r"truncated or unreadable .*; rendering it again"):
        again = load(toy_compact, image_size=16)
    assert again.path == path and len(again) == episodes
    assert again[1].observations["rgb_top"].shape[1:] == (16, 16, 3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # intact now: used as it is
        assert load(toy_compact, image_size=16).path == path


def test_first_render_shows_the_cache_path_and_a_progress_bar(toy_compact, capfd):
    ds = load(toy_compact, image_size=20)  # progress is on by default
    err = capfd.readouterr().err
    assert f"rendering 2 episodes of {toy_compact.name}" in err
    assert str(ds.path) in err and str(cache_dir()) in err
    # tqdm's bar: count, elapsed<remaining (the ETA) and the rate
    assert "2/2 [" in err and "<" in err
    assert "episode/s" in err or "s/episode" in err
    load(toy_compact, image_size=20)
    assert capfd.readouterr().err == ""  # the cache is read silently
    load(toy_compact, image_size=22, progress=False)
    assert capfd.readouterr().err == ""


def test_the_same_observations_are_rendered_once(toy_compact, monkeypatch):
    from stagegym.demos import replay
    from stagegym.demos.video import write_video

    first = load(toy_compact, progress=False)  # a compact path: obs_mode rgb, default cameras
    spelled_out = {"obs_mode": "rgb", "cameras": ["top", "hand"], "image_size": 64}
    assert cached_render(toy_compact, spelled_out, progress=False) == first.path
    assert cached_render(toy_compact, {"obs_mode": "rgb"}, progress=False) == first.path
    assert cached_render(toy_compact, {"image_size": 64}, progress=False) == first.path

    def no_render(*args, **kwargs):
        raise AssertionError("rendered again instead of reading the cache")

    monkeypatch.setattr(replay, "render_file", no_render)
    out = write_video(toy_compact, first.path.parent / "v.mp4", episodes=[0])
    assert out.stat().st_size > 0


def test_demos_video_of_a_task_reuses_what_load_rendered(monkeypatch, tmp_path, capfd):
    from stagegym.demos import replay
    from stagegym.demos.manifest import shipped_path
    from stagegym.demos.video import write_video

    load(TOY)
    capfd.readouterr()
    monkeypatch.setattr(replay, "render_file", lambda *a, **k: pytest.fail("rendered again"))
    write_video(TOY, tmp_path / "id.mp4", episodes=[0])
    write_video(shipped_path(TOY), tmp_path / "path.mp4", episodes=[0])  # the file by its path
    assert "rendering" not in capfd.readouterr().err


def test_load_task_id_renders_compact_demos_for_the_default_env():
    ds = load(TOY)
    assert ds.has_images and ds.path.is_relative_to(cache_dir())
    ds.validate(gym.make(TOY))
    assert len(ds) >= 10 and ds.successes.all()


def test_render_errors_name_the_file_and_episode(toy_compact, tmp_path):
    import h5py

    from stagegym.demos import DemoFormatError

    # every episode's states one value short: consistent within the file, so load accepts it,
    # but the env's states have one more value; the error surfaces while rendering
    path = tmp_path / "short-states.hdf5"
    path.write_bytes(toy_compact.read_bytes())
    with h5py.File(path, "a") as f:
        for name in f["data"]:
            states = f[f"data/{name}/states"][()]
            del f[f"data/{name}/states"]
            f[f"data/{name}/states"] = states[:, :-1]
    with pytest.raises(
        DemoFormatError,
        match=r"short-states\.hdf5: data/demo_0 \(seed 5\): replay failed: recorded state has",
    ):
        load(path)


def test_an_env_error_while_rendering_names_the_file_and_episode(
    toy_compact, tmp_path, monkeypatch
):
    from stagegym.demos import DemoReplayError, replay

    def crash(env, episode, **kwargs):
        raise RuntimeError("simulator crashed")

    monkeypatch.setattr(replay, "replay_episode", crash)
    with pytest.raises(
        DemoReplayError,
        match=r"compact\.hdf5: data/demo_0 \(seed 5\): replay failed: RuntimeError: simulator",
    ) as caught:
        render_file(toy_compact, tmp_path / "out.hdf5", progress=False)
    assert isinstance(caught.value.__cause__, RuntimeError)
    assert not (tmp_path / "out.hdf5").exists()


def test_stage_shift_counts_steps_early_or_late_never_a_missing_stage():
    assert stage_shift([0, 1, 1, 2], [0, 1, 1, 2]) == 0
    assert stage_shift([0, 0, 1, 1, 2], [0, 1, 1, 1, 2]) == 1  # late
    assert stage_shift([0, 1, 1, 2, 2], [0, 0, 1, 1, 2]) == 1  # early
    assert stage_shift([0, 0, 0, 1, 1], [0, 1, 1, 1, 1]) == 2
    assert stage_shift([0, 0, 2, 2], [0, 1, 2, 2]) == float("inf")  # stage 1 skipped
    assert stage_shift([0, 1, 0, 0], [0, 0, 0, 0]) == float("inf")  # a stage never recorded


def test_verify_counts_a_stage_one_step_off_only_within_the_tolerance(toy_file, tmp_path):
    path = tmp_path / "shifted.hdf5"
    shutil.copy(toy_file, path)
    with h5py.File(path, "r+") as f:
        rewards = f["data/demo_1/rewards"]
        first = int(np.flatnonzero(rewards[:] >= 1)[0])
        shifted = rewards[:]
        shifted[first - 1] = shifted[first]  # the recording reached stage 1 a step earlier
        rewards[...] = shifted
    strict = verify_replay(path, resync=True)
    assert (strict.reproduced, strict.replayed, strict.open_loop, strict.shifted) == (2, 3, 2, 0)
    tolerant = verify_replay(path, resync=True, stage_tolerance=1)
    assert (tolerant.reproduced, tolerant.open_loop, tolerant.shifted) == (3, 2, 1)


def test_runs_that_start_together_render_the_cache_entry_once(toy_compact, tmp_path):
    """A sweep's runs start at once on a cold cache: one renders the entry, the other waits
    for it and reads what it rendered (rather than being refused: "in use by pid ...")."""
    script = (  # each renders slowly, so that the two overlap
        "import time; import stagegym.demos.replay as r; slow = r.render_file; "
        "r.render_file = lambda *a, **k: (time.sleep(5), slow(*a, **k)); "
        f"print(r.cached_render({str(toy_compact)!r}, {{'image_size': 20}}))"
    )
    env = {**os.environ, "STAGEGYM_CACHE": str(tmp_path / "shared-cache")}
    runs = [subprocess.Popen([sys.executable, "-c", script], env=env, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True) for _ in range(2)]  # fmt: skip
    outputs = [run.communicate(timeout=300) for run in runs]
    assert [run.returncode for run in runs] == [0, 0], [err for _, err in outputs]
    paths = {out.strip() for out, _ in outputs}
    assert len(paths) == 1 and len(load(paths.pop())) == 2
    rendered = sum("stagegym: rendering" in err for _, err in outputs)
    waited = sum("stagegym: waiting for pid" in err for _, err in outputs)
    assert rendered == 1 and waited <= 1
