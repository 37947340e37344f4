"""load / DemoDataset: task ids, validation errors, slice sampling."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest

from stagegym.demos import DemoFormatError, DemoMismatchError, DemoNotFoundError, load

from .helpers import TOY


def test_load_task_id_gives_shipped_compact_file():
    ds = load("ToyPickPlace", render=False)
    assert ds.env_id == TOY and len(ds) >= 10 and ds.successes.all()
    assert not ds.has_images and ds.has_states
    assert len(set(ds.seeds)) == len(ds)  # distinct seeds


def test_load_unknown_source():
    with pytest.raises(DemoNotFoundError, match="no such demo file, and not a task id"):
        load("NoSuchTask")


def test_validate_accepts_the_recording_env(toy_file):
    load(toy_file).validate(gym.make(TOY))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"image_size": 32}, r"obs/rgb_top image size: file 64x64, env 32x32"),
        ({"cameras": ["top"]}, r"observation keys \['rgb_hand'\] are in the file but not the env"),
        (
            {"obs_mode": "rgb+state"},
            r"observation keys \['state'\] are in the env but not the file",
        ),
    ],
)
def test_validate_names_the_mismatch(toy_file, kwargs, message):
    with pytest.raises(DemoMismatchError, match=rf"toy\.hdf5 does not fit the env: .*{message}"):
        load(toy_file).validate(gym.make(TOY, **kwargs))


def test_validate_other_task_and_action_space(toy_file):
    class Other(gym.Env):
        observation_space = gym.spaces.Dict(
            {"proprio": gym.spaces.Box(-np.inf, np.inf, (5,), np.float32)}
        )
        action_space = gym.spaces.Box(-1, 1, (4,), np.float32)
        num_stages = 3

    with pytest.raises(DemoMismatchError) as info:
        load(toy_file).validate(Other())
    text = str(info.value)
    assert "stage count: file 2, env 3" in text
    assert "action shape: file (3,), env (4,)" in text
    assert "['rgb_hand', 'rgb_top'] are in the file but not the env" in text


def test_sample_shapes_and_content(toy_file):
    ds = load(toy_file, seed=0)
    batch = ds.sample(16, horizon=4)
    assert batch["rgb_top"].shape == (16, 5, 64, 64, 3) and batch["rgb_top"].dtype == np.uint8
    assert batch["proprio"].shape == (16, 5, 5)
    assert batch["actions"].shape == (16, 4, 3) and batch["rewards"].shape == (16, 4)
    for i in (0, 7):
        episode, start = ds[int(batch["episodes"][i])], int(batch["starts"][i])
        np.testing.assert_array_equal(
            batch["rgb_hand"][i], episode.observations["rgb_hand"][start : start + 5]
        )
        np.testing.assert_array_equal(batch["actions"][i], episode.actions[start : start + 4])
        np.testing.assert_array_equal(
            batch["stage_labels"][i], episode.stage_labels()[start : start + 4]
        )


def test_sample_is_seeded(toy_file):
    a = load(toy_file, seed=3).sample(8, 2, keys=["proprio"])
    b = load(toy_file, seed=3).sample(8, 2, keys=["proprio"])
    c = load(toy_file).sample(8, 2, keys=["proprio"], rng=3)
    for key in ("proprio", "episodes", "starts"):
        np.testing.assert_array_equal(a[key], b[key])
        np.testing.assert_array_equal(a[key], c[key])
    assert "rgb_top" not in a


def test_sample_covers_every_valid_start(toy_file):
    batch = load(toy_file, seed=0).sample(4000, horizon=100, keys=["proprio"])
    assert set(batch["starts"].tolist()) == {0}  # T=100: a 100-step slice starts at 0 only
    assert set(batch["episodes"].tolist()) == {0, 1, 2}


def test_sample_torch_channels_first(toy_file):
    torch = pytest.importorskip("torch")
    batch = load(toy_file, seed=0).sample(2, 3, as_torch=True, channels_first=True)
    assert isinstance(batch["rgb_top"], torch.Tensor)
    assert tuple(batch["rgb_top"].shape) == (2, 4, 3, 64, 64)
    assert batch["actions"].dtype == torch.float32


def test_sample_errors(toy_file):
    ds = load(toy_file)
    with pytest.raises(ValueError, match="no episode has 101 steps"):
        ds.sample(2, 101)
    with pytest.raises(KeyError, match="no observation key"):
        ds.sample(2, 3, keys=["rgb_front"])


def test_in_memory_and_pickle(toy_file):
    lazy, eager = load(toy_file, seed=1), load(toy_file, seed=1, in_memory=True)
    np.testing.assert_array_equal(lazy.sample(4, 3)["rgb_top"], eager.sample(4, 3)["rgb_top"])
    clone = pickle.loads(pickle.dumps(lazy))
    np.testing.assert_array_equal(clone[2].actions, lazy[2].actions)


def test_index_errors_and_summary(toy_file):
    ds = load(toy_file)
    with pytest.raises(IndexError, match="episode 3 out of range"):
        ds[3]
    assert ds[-1].index == 2
    assert ds.stage_histogram() == {0: 0, 1: 0, 2: 3}
    assert "episodes=3" in repr(ds)


def test_a_slice_gives_a_list_of_episodes(toy_file):
    ds = load(toy_file)
    assert [e.index for e in ds[:2]] == [0, 1]
    assert [e.index for e in ds[::-2]] == [2, 0] and ds[5:] == []
    np.testing.assert_array_equal(ds[1:][0].actions, ds[1].actions)
    assert ds[np.int64(1)].index == 1
    with pytest.raises(TypeError, match="integers or slices, not str"):
        ds["0"]


def test_compact_file(toy_compact):
    from stagegym.demos import DemoFormatError

    ds = load(toy_compact, render=False)
    assert ds.compact and not ds.has_observations and ds.has_states
    assert ds[0].observations == {} and ds[0].states.shape == (101, 10)
    with pytest.raises(DemoFormatError, match="compact file stores no observations"):
        ds.sample(2, 3)
    batch = ds.sample(2, 3, keys=[])
    assert batch["actions"].shape == (2, 3, 3) and "proprio" not in batch
    rendered = load(toy_compact)  # a compact path renders on load, like a task id
    assert rendered.has_images and not rendered.compact
    np.testing.assert_array_equal(rendered[1].states, ds[1].states)


def test_compact_needs_states(tmp_path):
    from stagegym.demos import RecordDemos

    with pytest.raises(ValueError, match="record_observations=False needs simulator states"):
        RecordDemos(
            gym.make(TOY), tmp_path / "x.hdf5", record_observations=False, record_states=False
        )


def _with_nan(src, tmp_path, name="data/demo_1/actions"):
    import h5py

    path = tmp_path / "nan.hdf5"
    path.write_bytes(src.read_bytes())
    with h5py.File(path, "a") as f:
        values = f[name][()]
        values[3] = np.nan
        del f[name]
        f[name] = values
    return path


def test_nan_actions_never_reach_a_batch(toy_file, tmp_path):
    path = _with_nan(toy_file, tmp_path)
    ds = load(path, seed=0)  # load reads no data: it cannot see NaN
    where = r"nan\.hdf5: data/demo_1/actions has 3 non-finite value\(s\) \(NaN or inf\), first"
    with pytest.raises(DemoFormatError, match=where):
        ds.validate(gym.make(TOY))
    with pytest.raises(DemoFormatError, match=where):
        ds.sample(4, horizon=3)
    with pytest.raises(DemoFormatError, match=where):
        ds[1]
    ds[0]  # the other episodes stay readable


def test_validate_without_env_checks_the_data(toy_file, tmp_path):
    load(toy_file).validate()
    with pytest.raises(DemoFormatError, match=r"data/demo_1/states has \d+ non-finite"):
        load(_with_nan(toy_file, tmp_path, "data/demo_1/states")).validate()


def test_states_of_one_episode_unlike_the_others(toy_file, tmp_path):
    import h5py

    path = tmp_path / "odd.hdf5"
    path.write_bytes(toy_file.read_bytes())
    with h5py.File(path, "a") as f:
        states = f["data/demo_2/states"][()]
        del f["data/demo_2/states"]
        f["data/demo_2/states"] = states[:, :-1]
    with pytest.raises(DemoFormatError, match=r"odd\.hdf5: data/demo_2/states has \d+ columns"):
        load(path)


def test_batches_use_the_file_vocabulary(toy_file):
    ds = load(toy_file, seed=0)
    batch = ds.sample(4, horizon=3, keys=["proprio"])
    assert set(batch) == {"proprio", "actions", "rewards", "stage_labels", "episodes", "starts"}
    assert batch["episodes"].dtype == np.int64 and batch["starts"].dtype == np.int64
    assert batch["rewards"].dtype == np.float32 and batch["stage_labels"].dtype == np.float32
    episode = ds[0]  # an Episode speaks the same names
    assert episode.actions.shape == (100, 3) and episode.rewards.shape == (100,)


def test_slices_reads_the_slices_asked_for(toy_file):
    ds = load(toy_file)
    batch = ds.slices([2, 0], [10, 96], horizon=4)
    assert batch["starts"].tolist() == [10, 96] and batch["episodes"].tolist() == [2, 0]
    np.testing.assert_array_equal(batch["rgb_top"][1], ds[0].observations["rgb_top"][96:])
    np.testing.assert_array_equal(batch["actions"][0], ds[2].actions[10:14])
    drawn = load(toy_file, seed=5).sample(6, horizon=4)
    again = ds.slices(drawn["episodes"], drawn["starts"], horizon=4)
    for key in drawn:
        np.testing.assert_array_equal(drawn[key], again[key])


@pytest.mark.parametrize(
    ("episodes", "starts", "message"),
    [
        ([3], [0], "no 4-step slice at step 0 of episode 3"),
        ([0], [97], "no 4-step slice at step 97 of episode 0"),
        ([0], [-1], "no 4-step slice at step -1 of episode 0"),
    ],
)
def test_slices_refuses_slices_outside_the_file(toy_file, episodes, starts, message):
    with pytest.raises(IndexError, match=message):
        load(toy_file).slices(episodes, starts, horizon=4)


def test_slices_refuses_mismatched_or_empty_positions(toy_file):
    ds = load(toy_file)
    with pytest.raises(ValueError, match="one non-zero length, got 2 and 1"):
        ds.slices([0, 1], [0], horizon=2)
    with pytest.raises(ValueError, match="horizon must be >= 1, got 0"):
        ds.slices([0], [0], horizon=0)


def _stack_off_centre(env) -> np.ndarray:
    """ToyStack's expert, except that it lets A go 0.04 off B's centre and leaves it there:
    through stages 1 and 2, then back to 0 without success."""
    from stagegym.envs.toy_stack import toy_stack_expert_action

    if env._held:
        offset = env._block_b + np.array([0.04, 0.0]) - env._block_a
        placed = np.linalg.norm(offset) < 1e-3
        move = np.zeros(2) if placed else np.clip(offset / 0.05, -1.0, 1.0)
        return np.array([*move, -1.0 if placed else 1.0], np.float32)
    if env.get_sim_state()[7] > 0.06:  # resting on B
        return np.array([0.0, 0.0, -1.0], np.float32)
    return toy_stack_expert_action(env)


def test_three_stage_labels_histogram_and_slices(tmp_path):
    from stagegym.demos import RecordDemos
    from stagegym.envs.toy_stack import toy_stack_expert_action

    task, path = "StageGym/ToyStack-v0", tmp_path / "stack.hdf5"
    env = RecordDemos(gym.make(task, obs_mode="state", cameras=()), path, source="test")
    for seed, policy in ((0, _stack_off_centre), (1, toy_stack_expert_action)):
        env.reset(seed=seed)
        done = False
        while not done:
            *_, terminated, truncated, _ = env.step(policy(env.unwrapped))
            done = terminated or truncated
    env.close()
    ds = load(path, seed=0)
    assert ds.num_stages == 3 and ds.stage_histogram() == {0: 0, 1: 0, 2: 1, 3: 1}
    dropped, stacked = ds[0], ds[1]
    assert dropped.max_stage == 2 and not dropped.success and stacked.success
    last_above = int(np.flatnonzero(dropped.rewards == 2)[-1])
    labels = dropped.stage_labels()
    assert (labels[: last_above + 1] == 2).all() and (labels[last_above + 1 :] == 0).all()
    assert (dropped.rewards[last_above + 1 :] == 0).all()  # let go off centre: stage 0
    assert (stacked.stage_labels() == 3).all()
    batch = ds.sample(32, horizon=4)
    for i in range(32):
        episode, start = ds[int(batch["episodes"][i])], int(batch["starts"][i])
        np.testing.assert_array_equal(
            batch["stage_labels"][i], episode.stage_labels()[start : start + 4]
        )


@pytest.mark.parametrize("in_memory", [False, True])
def test_load_opens_a_file_once(toy_file, toy_compact, monkeypatch, in_memory):
    """A 10,000-episode file took 83 s to load: its header and episode table were read twice
    (once to see whether it is compact, then again as the dataset returned)."""
    from collections import Counter
    from pathlib import Path

    import h5py

    opened: Counter[Path] = Counter()

    class CountingFile(h5py.File):
        def __init__(self, name, *args, **kwargs):
            opened[Path(name)] += 1
            super().__init__(name, *args, **kwargs)

    monkeypatch.setattr(h5py, "File", CountingFile)
    with load(toy_file, in_memory=in_memory) as ds:
        assert len(ds) == 3 and ds.has_images
    assert opened[toy_file] == 1
    for _ in range(2):  # rendered from it into the cache, then read from the cache
        opened.clear()
        with load(toy_compact, in_memory=in_memory) as ds:
            assert len(ds) == 2 and ds.path != toy_compact
        assert opened[toy_compact] == 1, opened
    from stagegym.demos.manifest import shipped_path

    opened.clear()
    with load("ToyPickPlace", render=False) as ds:
        assert ds.compact
    assert opened == {shipped_path("ToyPickPlace"): 1}
