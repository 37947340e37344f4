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
    metadata = dataset.storage.metadata
    assert metadata["author"] == {"StageGym"} and metadata["algorithm_name"] == ours.source
    assert metadata["description"] == (
        f"3 StageGym demonstrations of {ours.env_id} from {ours.source}, recorded {ours.created}"
    )
    for theirs, mine in zip(dataset.iterate_episodes(), ours, strict=True):
        # infos: the reset's and every step's, as Minari's DataCollector records them
        infos = theirs.infos
        assert sorted(infos) == ["max_stage", "stage", "stage_flags", "success"]
        assert sorted(infos["stage_flags"]) == ["block_grasped", "success"]
        columns = [infos[k] for k in ("stage", "success", "max_stage")]
        columns += infos["stage_flags"].values()
        assert {c.shape for c in columns} == {(mine.num_samples + 1,)}
        np.testing.assert_array_equal(infos["stage"][1:], mine.rewards)
        np.testing.assert_array_equal(infos["success"], infos["stage"] == ours.num_stages)
        np.testing.assert_array_equal(infos["stage_flags"]["success"], infos["success"])
        np.testing.assert_array_equal(infos["max_stage"], np.maximum.accumulate(infos["stage"]))
        assert bool(infos["success"].any()) == mine.success
        np.testing.assert_array_equal(theirs.actions, mine.actions)
        np.testing.assert_array_equal(theirs.rewards, mine.rewards)
        np.testing.assert_array_equal(theirs.observations["proprio"], mine.observations["proprio"])
        # Minari's HDF5 storage keeps images as JPEG: close, not equal
        diff = np.abs(theirs.observations["rgb_top"].astype(int) - mine.observations["rgb_top"])
        assert diff.mean() < 5
    env = dataset.recover_environment()
    ours.validate(env)


def test_export_minari_metadata_flags(toy_compact, minari_root, capsys):
    import minari

    from stagegym.cli import main

    args = ["demos", "export-minari", str(toy_compact), "stagegym/ToyPickPlace/flags-v0"]
    flags = ["--author", "Ada", "--author-email", "ada@example.org", "--description", "two"]
    assert main([*args, *flags, "--code-permalink", "https://example.org/x", "--quiet"]) == 0
    assert "with 2 episodes" in capsys.readouterr().out
    metadata = minari.load_dataset("stagegym/ToyPickPlace/flags-v0").storage.metadata
    assert metadata["author"] == {"Ada"} and metadata["author_email"] == {"ada@example.org"}
    assert metadata["description"] == "two"
    assert metadata["code_permalink"] == "https://example.org/x"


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
