"""RecordDemos on the toy task: contents, filters, appending, atomicity."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import warnings

import gymnasium as gym
import numpy as np
import pytest

from stagegym.demos import DemoMismatchError, DemoWriter, RecordDemos, load

from .helpers import TOY, record


def test_recorded_contents_match_the_env(toy_file):
    ds = load(toy_file)
    assert len(ds) == 3 and ds.seeds == [0, 1, 2]
    assert ds.env_id == TOY and ds.num_stages == 2 and ds.source == "expert"
    env = gym.make(TOY)
    for episode in ds:
        obs, _ = env.reset(seed=episode.seed)
        assert episode.num_samples == 100
        assert episode.observations["rgb_top"].shape == (101, 64, 64, 3)
        assert episode.observations["rgb_top"].dtype == np.uint8
        np.testing.assert_array_equal(episode.observations["rgb_top"][0], obs["rgb_top"])
        np.testing.assert_array_equal(episode.states[0], env.unwrapped.get_sim_state())
        assert episode.actions.dtype == np.float32 and episode.actions.shape == (100, 3)
        assert episode.truncations[-1] and not episode.truncations[:-1].any()
        assert not episode.terminations.any()
        assert episode.success and episode.max_stage == 2
        assert episode.rewards.max() == 2
        assert episode.attrs["final_success"] is True


def test_images_are_chunked_per_frame_and_compressed(toy_file):
    import h5py

    with h5py.File(toy_file, "r") as f:
        images = f["data/demo_0/obs/rgb_top"]
        assert images.chunks == (1, 64, 64, 3)
        assert images.compression == "gzip"
        assert f["data/demo_0/states"].dtype == np.float64
        assert f.attrs["format_version"] == 1


def test_successful_only_keeps_only_successes(tmp_path):
    path = record(tmp_path / "r.hdf5", [0, 1, 2], policy="random", successful_only=True)
    ds = load(path)
    assert len(ds) == 0  # random actions do not solve the toy task


def test_failed_episodes_kept_by_default(tmp_path):
    ds = load(record(tmp_path / "r.hdf5", [0, 1], policy="random"))
    assert len(ds) == 2 and not ds.successes.any()


def test_append_keeps_earlier_episodes(tmp_path):
    path = record(tmp_path / "a.hdf5", [0, 1])
    before = load(path)[1]
    record(path, [7])
    ds = load(path)
    assert ds.seeds == [0, 1, 7]
    np.testing.assert_array_equal(ds[1].actions, before.actions)
    record(path, [9], mode="w")
    assert load(path).seeds == [9]


def test_append_with_other_settings_is_refused(tmp_path):
    path = record(tmp_path / "a.hdf5", [0])
    with pytest.raises(DemoMismatchError, match=r"a\.hdf5: cannot append: the file's env_kwargs"):
        record(path, [1], make_kwargs={"image_size": 32})
    assert load(path).seeds == [0]


def test_episode_cut_by_reset_is_dropped(tmp_path):
    path = tmp_path / "cut.hdf5"
    env = RecordDemos(gym.make(TOY), path)
    env.reset(seed=0)
    for _ in range(5):
        env.step(env.action_space.sample())
    env.reset(seed=1)  # the first episode never ended
    done = False
    while not done:
        *_, terminated, truncated, _ = env.step(env.action_space.sample())
        done = terminated or truncated
    env.close()
    assert load(path).seeds == [1]


def test_seed_drawn_when_reset_without_seed(tmp_path):
    path = tmp_path / "s.hdf5"
    env = RecordDemos(gym.make(TOY, terminate_on_success=True), path)
    env.reset()
    seed = env.unwrapped.episode_seed
    done = False
    while not done:
        *_, terminated, truncated, _ = env.step(env.action_space.sample())
        done = terminated or truncated
    env.close()
    assert load(path).seeds == [seed]


def _play(env, seed):
    env.reset(seed=seed)
    done = False
    while not done:
        *_, terminated, truncated, _ = env.step(env.action_space.sample())
        done = terminated or truncated


def _dead_pid() -> int:
    proc = subprocess.Popen(["true"])
    proc.wait()  # reaped: no process has this id any more
    return proc.pid


def _partials(path):
    return sorted(path.parent.glob(f".{path.name}.*.partial"))


def test_interrupted_batched_recording_is_recovered(tmp_path):
    path = record(tmp_path / "i.hdf5", [0, 1])
    script = textwrap.dedent(
        f"""
        import os, signal, gymnasium as gym, stagegym
        from stagegym.demos import RecordDemos
        env = RecordDemos(gym.make("{TOY}"), {str(path)!r}, commit_every=None)
        for seed in (2, 3):
            env.reset(seed=seed)
            done = False
            while not done:
                *_, te, tr, _ = env.step(env.action_space.sample())
                done = te or tr
        os.kill(os.getpid(), signal.SIGKILL)  # dies before close()
        """
    )
    proc = subprocess.run([sys.executable, "-c", script], check=False)
    assert proc.returncode == -9
    ds = load(path)
    assert ds.seeds == [0, 1]  # the previous version stays intact...
    ds[1]
    (leftover,) = _partials(path)
    # ...and the next writer of the file recovers the finished episodes the dead one held
    with pytest.warns(
        RuntimeWarning, match=rf"i\.hdf5: recovered 2 episode\(s\) .*{leftover.name}"
    ):
        env = RecordDemos(gym.make(TOY), path)
    env.close()
    ds = load(path)
    assert ds.seeds == [0, 1, 2, 3] and _partials(path) == []
    for episode in ds:
        assert episode.num_samples == 100


def test_sigkill_loses_no_finished_episode(tmp_path):
    path = tmp_path / "k.hdf5"
    script = textwrap.dedent(
        f"""
        import gymnasium as gym, stagegym
        from stagegym.demos import RecordDemos
        env = RecordDemos(gym.make("{TOY}"), {str(path)!r})  # default commit_every
        for seed in range(1000):
            env.reset(seed=seed)
            done = False
            while not done:
                *_, te, tr, _ = env.step(env.action_space.sample())
                done = te or tr
            print("finished", seed + 1, flush=True)
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        for line in proc.stdout:
            if line.split() == ["finished", "3"]:
                break
        proc.send_signal(signal.SIGKILL)  # mid-episode or mid-write: wherever it is
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == -9
    ds = load(path)
    assert len(ds) >= 3 and ds.seeds == list(range(len(ds)))
    for episode in ds:
        assert episode.num_samples == 100
    # a leftover partial file is recovered or removed (with a warning naming it) on next open
    leftovers = _partials(path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        RecordDemos(gym.make(TOY), path).close()
    for leftover in leftovers:
        assert any(leftover.name in str(w.message) for w in caught), caught
    assert _partials(path) == [] and load(path).seeds == ds.seeds


def test_unreadable_leftover_partial_is_removed_with_a_warning(tmp_path):
    path = record(tmp_path / "u.hdf5", [0])
    junk = tmp_path / f".u.hdf5.{_dead_pid()}.abcd1234.partial"
    junk.write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 100)  # killed right after it began
    live = tmp_path / f".u.hdf5.{os.getpid()}.efgh5678.partial"  # a live writer's: kept
    live.write_bytes(b"")
    with pytest.warns(RuntimeWarning, match=rf"removed {junk.name}: .*could not be opened"):
        RecordDemos(gym.make(TOY), path).close()
    assert not junk.exists() and live.exists()
    assert load(path).seeds == [0]


@pytest.mark.parametrize("seed", [2**64, 2**63, -1, 1.5])
def test_unstorable_seed_is_refused_at_reset(tmp_path, seed):
    env = RecordDemos(gym.make(TOY), tmp_path / "s.hdf5")
    with pytest.raises(
        ValueError,
        match=rf"s\.hdf5.*reset: seed {seed!r} cannot be stored.*"
        r"integers in 0 \.\. 2\*\*63 - 1",
    ):
        env.reset(seed=seed)
    env.close()


def test_failed_episode_write_rolls_back_that_episode_only(tmp_path, monkeypatch):
    from stagegym.demos import writer

    path = record(tmp_path / "f.hdf5", [0, 1])
    env = RecordDemos(gym.make(TOY), path)
    real_write = writer._write

    def failing_write(group, name, data, **kwargs):
        if name == "rewards":  # after the attributes, observations and actions
            raise OSError("disk full")
        real_write(group, name, data, **kwargs)

    monkeypatch.setattr(writer, "_write", failing_write)
    with pytest.raises(OSError, match="disk full"):
        _play(env, 2)
    monkeypatch.setattr(writer, "_write", real_write)
    _play(env, 3)
    env.close()
    ds = load(path)
    assert ds.seeds == [0, 1, 3]
    ds.validate(gym.make(TOY))
    for episode in ds:
        assert episode.num_samples == 100


def test_unstorable_seed_in_an_appended_episode_keeps_the_file(tmp_path):
    from .bad_files import synthetic_episode, write_synthetic

    path = write_synthetic(tmp_path / "many.hdf5", list(range(25)))
    env = gym.make(TOY)
    w = DemoWriter.for_env(path, env, env_id=TOY, env_kwargs={}, source="test")
    with pytest.raises(ValueError, match=r"many\.hdf5: data/demo_25: seed 18446744073709551616"):
        w.add_episode(synthetic_episode(env, 2**64))
    w.add_episode(synthetic_episode(env, 99))
    w.commit()
    ds = load(path)
    assert ds.seeds == [*range(25), 99]
    ds.validate(env)


def test_commit_every_makes_episodes_durable(tmp_path):
    path = tmp_path / "c.hdf5"
    env = RecordDemos(gym.make(TOY), path, commit_every=1)
    for seed in (0, 1):
        env.reset(seed=seed)
        done = False
        while not done:
            *_, terminated, truncated, _ = env.step(env.action_space.sample())
            done = terminated or truncated
        assert load(path).seeds == list(range(seed + 1))
    env.close()


def test_needs_dict_observations(tmp_path):
    env = gym.wrappers.FlattenObservation(gym.make(TOY, obs_mode="state", cameras=()))
    with pytest.raises(TypeError, match="needs a Dict observation space"):
        RecordDemos(env, tmp_path / "x.hdf5")


def test_an_episode_readers_would_refuse_is_not_written(tmp_path):
    import dataclasses

    from .bad_files import synthetic_episode, write_synthetic

    path = write_synthetic(tmp_path / "two.hdf5", [0, 1])
    env = gym.make(TOY)
    w = DemoWriter.for_env(path, env, env_id=TOY, env_kwargs={}, source="test")
    good = synthetic_episode(env, 2)
    for bad, message in (
        (dataclasses.replace(good, success=True), "success is True but max_stage is 0 of 2"),
        (dataclasses.replace(good, max_stage=99), r"max_stage 99 is not in 0 \.\. 2"),
    ):
        with pytest.raises(ValueError, match=rf"two\.hdf5: data/demo_2: {message}"):
            w.add_episode(bad)
    w.add_episode(good)
    w.commit()
    assert load(path).seeds == [0, 1, 2]


def test_bool_or_complex_actions_are_refused(tmp_path):
    """They were stored as float32: True as 1.0, a complex number without its imaginary part."""
    from gymnasium import spaces

    from .bad_files import synthetic_episode

    path = tmp_path / "actions.hdf5"
    env = gym.make(TOY)
    w = DemoWriter.for_env(path, env, env_id=TOY, env_kwargs={}, source="test", mode="w")
    good = synthetic_episode(env, 0)
    for dtype in ("bool", "complex64"):
        good.actions = good.actions.astype(dtype)
        with pytest.raises(ValueError) as info:
            w.add_episode(good)
        assert str(info.value) == (
            f"{path}: data/demo_0: actions have dtype {dtype}; demo files store actions as "
            "float32, so they must be real numbers (not bool or complex)"
        )
    w.abort()
    with pytest.raises(ValueError, match=rf"{path}: the action space has dtype bool; demo"):
        DemoWriter(path, env_id=TOY, env_kwargs={}, num_stages=2,
                   observation_space=env.observation_space, source="test",
                   action_space=spaces.Box(0, 1, (3,), bool))  # fmt: skip
    assert list(tmp_path.iterdir()) == []


def test_a_second_writer_of_the_same_file_is_refused_naming_the_first(tmp_path):
    from stagegym.errors import RunLockedError

    path = tmp_path / "demos.hdf5"
    first = RecordDemos(gym.make(TOY, obs_mode="state", cameras=()), path)
    try:
        with pytest.raises(RunLockedError, match=f"is in use by pid {os.getpid()}") as info:
            RecordDemos(gym.make(TOY, obs_mode="state", cameras=()), path)
        assert str(path) in str(info.value) and "write another file" in str(info.value)
        with pytest.raises(RunLockedError):  # a bare writer too
            DemoWriter.for_env(path, gym.make(TOY), env_id=TOY, env_kwargs={}, source="x")
    finally:
        first.close()
    second = RecordDemos(gym.make(TOY, obs_mode="state", cameras=()), path)  # free again
    second.close()
    assert not (tmp_path / ".demos.hdf5.lock").exists()


def test_two_recorders_in_two_processes_never_mix_their_episodes(tmp_path):
    """The second process is refused while the first records; the file holds the first's."""
    path, release = tmp_path / "demos.hdf5", tmp_path / "release"
    # the first keeps recording until the test releases it: however slowly the second
    # process starts on a loaded machine, it finds the file held
    script = textwrap.dedent(f"""
        import pathlib, sys, time, gymnasium as gym, stagegym
        from stagegym.demos import RecordDemos
        from stagegym.envs.toy import toy_expert_action
        env = RecordDemos(gym.make({TOY!r}, obs_mode="state", cameras=()), {str(path)!r})
        print("holding", flush=True)
        for seed in range(int(sys.argv[1]), int(sys.argv[1]) + 3):
            env.reset(seed=seed)
            done = False
            while not done:
                _, _, term, trunc, _ = env.step(toy_expert_action(env.unwrapped))
                done = term or trunc
        deadline = time.monotonic() + 120
        while not pathlib.Path({str(release)!r}).exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        env.close()
    """)
    first = subprocess.Popen([sys.executable, "-c", script, "0"], stdout=subprocess.PIPE,
                             text=True)  # fmt: skip
    assert first.stdout is not None and first.stdout.readline().strip() == "holding"
    second = subprocess.run([sys.executable, "-c", script, "100"], capture_output=True,
                            text=True, timeout=120)  # fmt: skip
    release.touch()
    assert first.wait(timeout=120) == 0
    assert second.returncode != 0 and "is in use by pid" in second.stderr
    assert sorted(ep.seed for ep in load(path)) == [0, 1, 2]


def test_a_full_disk_is_one_clear_error_and_keeps_the_earlier_episodes(tmp_path, monkeypatch):
    """HDF5 writes that hit a full disk can crash the process; the writers check first."""
    import errno
    import shutil
    from collections import namedtuple

    path = tmp_path / "demos.hdf5"
    record(path, [0, 1])
    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(10**6, 10**6 - 100, 100))
    with pytest.raises(OSError, match="No space left on device") as info:
        record(path, [2])  # appending copies the file first: refused before that
    assert info.value.errno == errno.ENOSPC and str(path) in str(info.value)
    monkeypatch.undo()
    free = shutil.disk_usage(tmp_path).free
    writer_free = iter([free, 100])  # room for the copy, none for the episode
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(free, 0, next(writer_free, 100)))
    with pytest.raises(OSError, match=r"episode data/demo_2.*nothing was written"):
        record(path, [2])
    monkeypatch.undo()
    assert [ep.seed for ep in load(path)] == [0, 1]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demos.hdf5"]  # no partial, no lock
