"""Minari export (built-in task) and ManiSkill import error cases that need no simulator."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from stagegym.demos import DemoFormatError, DemoNotFoundError, load
from stagegym.demos.interop import export_minari, import_maniskill


@pytest.fixture
def minari_root(tmp_path, monkeypatch):
    pytest.importorskip("minari")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    return tmp_path / "minari"


def test_export_minari_roundtrip(toy_file, minari_root):
    import minari

    export_minari(toy_file, "stagegym/ToyPickPlace/test-v0")
    dataset = minari.load_dataset("stagegym/ToyPickPlace/test-v0")
    assert dataset.total_episodes == 3 and dataset.total_steps == 300
    ours = load(toy_file)
    for theirs, mine in zip(dataset.iterate_episodes(), ours, strict=True):
        np.testing.assert_array_equal(theirs.actions, mine.actions)
        np.testing.assert_array_equal(theirs.rewards, mine.rewards)
        np.testing.assert_array_equal(theirs.observations["proprio"], mine.observations["proprio"])
        # Minari's HDF5 storage keeps images as JPEG: close, not equal
        diff = np.abs(theirs.observations["rgb_top"].astype(int) - mine.observations["rgb_top"])
        assert diff.mean() < 5
    env = dataset.recover_environment()
    ours.validate(env)


def test_import_maniskill_errors(tmp_path):
    with pytest.raises(DemoNotFoundError, match="no such ManiSkill trajectory file"):
        import_maniskill(tmp_path / "none.h5", tmp_path / "out.hdf5")
    traj = tmp_path / "t.h5"
    with h5py.File(traj, "w") as f:
        f["traj_0/actions"] = np.zeros((4, 7), np.float32)
    with pytest.raises(DemoNotFoundError, match=r"t\.json: the JSON sidecar of .* is missing"):
        import_maniskill(traj, tmp_path / "out.hdf5")
    (tmp_path / "t.json").write_text(json.dumps({"foo": 1}))
    with pytest.raises(DemoFormatError, match="not a ManiSkill trajectory sidecar"):
        import_maniskill(traj, tmp_path / "out.hdf5")
    (tmp_path / "t.json").write_text(
        json.dumps({"env_info": {"env_id": "OpenCabinetDrawer-v1"}, "episodes": []})
    )
    with pytest.raises(DemoFormatError, match="'OpenCabinetDrawer-v1' is not behind any"):
        import_maniskill(traj, tmp_path / "out.hdf5")
    assert not (tmp_path / "out.hdf5").exists()
