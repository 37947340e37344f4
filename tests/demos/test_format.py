"""The format's error cases: every unreadable file gets a DemoFormatError naming it."""

from __future__ import annotations

import shutil

import h5py
import numpy as np
import pytest
from gymnasium import spaces

from stagegym.demos import DemoFormatError, DemoNotFoundError, load
from stagegym.demos.format import AtomicH5, space_from_json, space_to_json


def test_space_json_roundtrip():
    space = spaces.Dict(
        {
            "rgb_top": spaces.Box(0, 255, (8, 8, 3), np.uint8),
            "proprio": spaces.Box(-np.inf, np.inf, (5,), np.float32),
            "mixed": spaces.Box(
                np.array([-1, 0], np.float32), np.array([1, np.inf], np.float32), dtype=np.float32
            ),
            "choice": spaces.Discrete(4, start=1),
        }
    )
    back = space_from_json(space_to_json(space))
    assert back == space
    with pytest.raises(TypeError, match="support Box, Discrete and Dict"):
        space_to_json(spaces.MultiBinary(3))


def test_atomic_write_abort_leaves_nothing(tmp_path):
    target = tmp_path / "x.hdf5"
    with pytest.raises(RuntimeError), AtomicH5(target) as f:
        f.create_dataset("a", data=[1])
        raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []


def test_atomic_append_keeps_original_until_commit(tmp_path):
    target = tmp_path / "x.hdf5"
    with AtomicH5(target) as f:
        f.create_dataset("a", data=[1])
    h5 = AtomicH5(target, keep_existing=True)
    h5.file.create_dataset("b", data=[2])
    with h5py.File(target, "r") as f:
        assert sorted(f) == ["a"]  # not visible before commit
    h5.commit()
    with h5py.File(target, "r") as f:
        assert sorted(f) == ["a", "b"]


def test_missing_file(tmp_path):
    with pytest.raises(DemoNotFoundError, match="no such demo file"):
        load(tmp_path / "nope.hdf5")


def test_directory(tmp_path):
    (tmp_path / "d.hdf5").mkdir()
    with pytest.raises(DemoFormatError, match="is a directory"):
        load(tmp_path / "d.hdf5")


def test_empty_file(tmp_path):
    (tmp_path / "e.hdf5").write_bytes(b"")
    with pytest.raises(DemoFormatError, match=r"e\.hdf5: the file is empty"):
        load(tmp_path / "e.hdf5")


def test_not_hdf5(tmp_path):
    (tmp_path / "t.hdf5").write_text("hello, this is text")
    with pytest.raises(DemoFormatError, match=r"t\.hdf5: not an HDF5 file"):
        load(tmp_path / "t.hdf5")


def test_truncated_file(toy_file, tmp_path):
    cut = tmp_path / "cut.hdf5"
    data = toy_file.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(DemoFormatError, match=r"cut\.hdf5: truncated HDF5 file"):
        load(cut)


def test_corrupt_chunk(toy_file, tmp_path):
    bad = tmp_path / "bad.hdf5"
    shutil.copyfile(toy_file, bad)
    with h5py.File(bad, "r") as f:
        offset = f["data/demo_1/obs/rgb_top"].id.get_chunk_info(50).byte_offset
    with open(bad, "r+b") as fh:  # overwrite one compressed image chunk with garbage
        fh.seek(offset)
        fh.write(b"\xff" * 64)
    ds = load(bad)
    with pytest.raises(DemoFormatError, match=r"bad\.hdf5: data/demo_1/obs/rgb_top cannot be"):
        ds[1]


@pytest.mark.parametrize(
    ("layout", "hint"),
    [
        ({"traj_0/actions": [1.0]}, "ManiSkill"),
        ({"episode_0/actions": [1.0]}, "Minari"),
        ({"data/demo_0/actions": [1.0]}, "robomimic"),
    ],
)
def test_other_formats(tmp_path, layout, hint):
    path = tmp_path / "other.hdf5"
    with h5py.File(path, "w") as f:
        for name, value in layout.items():
            f.create_dataset(name, data=value)
    with pytest.raises(DemoFormatError, match=rf"other\.hdf5: not a StageGym demo file.*{hint}"):
        load(path)


def _edited(src, tmp_path, edit):
    path = tmp_path / "edited.hdf5"
    shutil.copyfile(src, path)
    with h5py.File(path, "a") as f:
        edit(f)
    return path


def test_newer_version(toy_file, tmp_path):
    path = _edited(toy_file, tmp_path, lambda f: f.attrs.__setitem__("format_version", 99))
    with pytest.raises(DemoFormatError, match="format_version 99 is newer"):
        load(path)


def test_missing_file_attribute(toy_file, tmp_path):
    path = _edited(toy_file, tmp_path, lambda f: f.attrs.__delitem__("env_kwargs"))
    with pytest.raises(DemoFormatError, match=r"missing file attribute\(s\) \['env_kwargs'\]"):
        load(path)


def test_missing_dataset(toy_file, tmp_path):
    path = _edited(toy_file, tmp_path, lambda f: f.__delitem__("data/demo_2/rewards"))
    with pytest.raises(DemoFormatError, match=r"data/demo_2: missing dataset\(s\) \['rewards'\]"):
        load(path)


def test_missing_obs_key(toy_file, tmp_path):
    path = _edited(toy_file, tmp_path, lambda f: f.__delitem__("data/demo_0/obs/rgb_hand"))
    with pytest.raises(DemoFormatError, match="data/demo_0: missing obs/rgb_hand"):
        load(path)


def test_inconsistent_lengths(toy_file, tmp_path):
    def edit(f):
        del f["data/demo_1/actions"]
        f["data/demo_1/actions"] = np.zeros((7, 3), np.float32)

    path = _edited(toy_file, tmp_path, edit)
    with pytest.raises(DemoFormatError, match="demo_1: num_samples is 100 but actions has 7 rows"):
        load(path)


def test_unexpected_group(toy_file, tmp_path):
    path = _edited(toy_file, tmp_path, lambda f: f.create_group("data/junk"))
    with pytest.raises(DemoFormatError, match="unexpected group data/junk"):
        load(path)


@pytest.mark.parametrize("version", ["abc", 1.5, True])
def test_invalid_version_names_the_file(toy_file, tmp_path, version):
    path = _edited(toy_file, tmp_path, lambda f: f.attrs.__setitem__("format_version", version))
    with pytest.raises(DemoFormatError, match=r"edited\.hdf5: invalid format_version .*integer"):
        load(path)


@pytest.mark.parametrize("source", ["", "  "])
def test_empty_path(source):
    with pytest.raises(DemoNotFoundError, match=rf"^{source!r}: empty path, expected a demo file"):
        load(source)
