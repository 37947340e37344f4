"""One real task per simulator, end to end: RecordDemos -> load -> validate -> replay at
another image size -> Minari export (and, for ManiSkill, import of ManiSkill's own files).

Episodes are short (random actions, compact recording) so the module stays within its time
budget; the episodes' content is not the point, the format's round trip is.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import stagegym  # noqa: F401 - registers the ids
from stagegym.demos import RecordDemos, load, replay_episode
from stagegym.demos.interop import export_minari

COMPACT = {"obs_mode": "state", "cameras": ()}


def _record(task: str, path, seeds, **make_kwargs):
    kwargs = {**COMPACT, **make_kwargs}
    env = RecordDemos(gym.make(task, **kwargs), path, source="random")
    env.action_space.seed(0)
    try:
        for seed in seeds:
            env.reset(seed=seed)
            done = False
            while not done:
                *_, terminated, truncated, _ = env.step(env.action_space.sample())
                done = terminated or truncated
    finally:
        env.close()
    return path


def _round_trip(
    task: str,
    tmp_path,
    monkeypatch,
    *,
    image_size: int,
    cameras=None,
    seeds=(3, 4),
):
    path = _record(task, tmp_path / "demo.hdf5", seeds)
    ds = load(path)
    assert len(ds) == len(seeds) and ds.seeds == list(seeds) and ds.has_states
    env = gym.make(task, **COMPACT)
    ds.validate(env)
    for episode in ds:  # stage rewards and states reproduce from seed + actions alone
        result = replay_episode(env, episode.head(30), mode="actions")
        assert result.rewards_match and result.max_state_error < 1e-2
    env.close()

    # another image size / camera set; a prefix keeps the rendering cost small
    kwargs = {"image_size": image_size, **({"cameras": cameras} if cameras else {})}
    rgb = gym.make(task, **kwargs)
    result = replay_episode(rgb, ds[0].head(8))
    assert result.rewards_match
    fresh, _ = rgb.reset(seed=ds[0].seed)
    for key, value in fresh.items():
        replayed = result.episode.observations[key]
        assert replayed.shape == (9, *value.shape)
        np.testing.assert_array_equal(replayed[0], value)
    rgb.close()

    pytest.importorskip("minari")
    import minari

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    export_minari(path, "stagegym/test/random-v0")
    exported = minari.load_dataset("stagegym/test/random-v0")
    assert exported.total_episodes == len(seeds)
    first = next(iter(exported.iterate_episodes()))
    np.testing.assert_array_equal(first.actions, ds[0].actions)
    return ds


@pytest.mark.metaworld
def test_metaworld_round_trip(tmp_path, monkeypatch):
    _round_trip("StageGym/MetaWorldPickPlace-v0", tmp_path, monkeypatch, image_size=64)


@pytest.mark.robosuite
def test_robosuite_round_trip(tmp_path, monkeypatch):
    # The robosuite adapter's reset(seed) is not bit-deterministic across env instances (the
    # cube's orientation differs by ~1e-3), so a replayed first frame may differ from a fresh
    # reset in a few edge pixels. One episode: robosuite steps slowly.
    _round_trip(
        "StageGym/RobosuiteLift-v0",
        tmp_path,
        monkeypatch,
        image_size=48,
        cameras=["agentview"],
        seeds=(3,),
    )


@pytest.mark.maniskill
def test_maniskill_round_trip(tmp_path, monkeypatch):
    _round_trip("StageGym/PickPlace-v0", tmp_path, monkeypatch, image_size=64, cameras=["base"])


@pytest.mark.maniskill
def test_import_maniskill_record_episode(tmp_path):
    """A file from ManiSkill's RecordEpisode, each action repeated twice (our action repeat),
    imports with exact actions and replays in the StageGym task step for step."""
    import mani_skill.envs  # noqa: F401 - registers PickCube-v1
    from mani_skill.utils.wrappers.record import RecordEpisode

    from stagegym.demos.interop import import_maniskill

    raw = gym.make(
        "PickCube-v1",
        obs_mode="state",
        control_mode="pd_ee_delta_pose",
        robot_uids="panda_wristcam",
        render_mode=None,
        sim_backend="physx_cpu",
    )
    raw = RecordEpisode(
        raw, str(tmp_path), trajectory_name="ms", save_video=False, source_type="test"
    )
    rng = np.random.default_rng(0)
    raw.reset(seed=11)
    for _ in range(10):
        action = rng.uniform(-1, 1, 7).astype(np.float32)
        raw.step(action)
        raw.step(action)
    raw.close()

    path = import_maniskill(tmp_path / "ms.h5", tmp_path / "imported.hdf5", progress=False)
    ds = load(path)
    assert len(ds) == 1 and ds.env_id == "StageGym/PickPlace-v0" and ds.seeds == [11]
    episode = ds[0]
    assert episode.num_samples == 10 and episode.truncations[-1]
    import h5py

    with h5py.File(tmp_path / "ms.h5", "r") as f:
        np.testing.assert_array_equal(episode.actions, f["traj_0/actions"][::2])
    env = gym.make("StageGym/PickPlace-v0", **COMPACT)
    ds.validate(env)
    result = replay_episode(env, episode, mode="actions")
    # states come from ManiSkill's float32 env states, set before every control step
    assert result.rewards_match and result.max_state_error < 1e-2
    env.close()
