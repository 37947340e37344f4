"""robomimic export (built-in task): the layout robomimic reads, and robomimic's own loader."""

from __future__ import annotations

import json
import os

import h5py
import numpy as np
import pytest

from stagegym.cli import main
from stagegym.demos import load
from stagegym.demos.interop import ROBOMIMIC_GYM_TYPE, export_robomimic

from .helpers import TOY


@pytest.fixture(scope="module")
def exported(toy_compact, tmp_path_factory):
    """The compact toy file exported at one camera, 24 px, half of the demos for validation."""
    folder = tmp_path_factory.mktemp("robomimic")
    out = folder / "toy.hdf5"
    with pytest.MonkeyPatch.context() as patch:
        # module-scoped, so set up before the per-test private cache: it needs its own
        patch.setenv("STAGEGYM_CACHE", str(folder / "cache"))
        export_robomimic(toy_compact, out, cameras=["top"], image_size=24, valid_fraction=0.5)
    return out


def check_robomimic_layout(path, obs_keys) -> dict[str, int]:
    """What robomimic 0.3's ``SequenceDataset`` and ``get_env_metadata_from_dataset`` read,
    checked by hand; returns demo name -> T."""
    with h5py.File(path, "r") as f:
        env_meta = json.loads(f["data"].attrs["env_args"])
        assert set(env_meta) == {"env_name", "type", "env_kwargs"}
        demos = sorted(f["data"], key=lambda n: int(n.split("_")[1]))
        train = [n.decode() for n in f["mask/train"][:]]
        valid = [n.decode() for n in f["mask/valid"][:]]
        assert sorted(train + valid) == sorted(demos) and not set(train) & set(valid)
        lengths = {}
        for name in demos:
            demo = f[f"data/{name}"]
            t = int(demo.attrs["num_samples"])
            for key in obs_keys:
                assert demo[f"obs/{key}"].shape[0] == t, (name, key)
                assert demo[f"next_obs/{key}"].shape == demo[f"obs/{key}"].shape
            for key in ("actions", "rewards", "dones", "states"):
                assert demo[key].shape[0] == t, (name, key)
            assert demo["dones"][-1] == 1
            lengths[name] = t
        assert f["data"].attrs["total"] == sum(lengths.values())
    return lengths


def test_export_layout_and_content(exported, toy_compact):
    lengths = check_robomimic_layout(exported, ["proprio", "rgb_top"])
    ours = load(toy_compact, cameras=["top"], image_size=24)
    assert len(lengths) == len(ours) == 2
    with h5py.File(exported, "r") as f:
        assert json.loads(f["data"].attrs["env_args"]) == {
            "env_name": TOY,
            "type": ROBOMIMIC_GYM_TYPE,
            "env_kwargs": ours.env_kwargs,
        }
        assert len(f["mask/valid"]) == 1
        for episode in ours:
            demo = f[f"data/demo_{episode.index}"]
            assert sorted(demo["obs"]) == sorted(episode.observations) == sorted(demo["next_obs"])
            for key, rows in episode.observations.items():
                np.testing.assert_array_equal(demo[f"obs/{key}"][()], rows[:-1])
                np.testing.assert_array_equal(demo[f"next_obs/{key}"][()], rows[1:])
            np.testing.assert_array_equal(demo["actions"][()], episode.actions)
            np.testing.assert_array_equal(demo["rewards"][()], episode.rewards)
            np.testing.assert_array_equal(demo["states"][()], episode.states[:-1])
            done = episode.terminations | episode.truncations
            np.testing.assert_array_equal(demo["dones"][()], done.astype(np.int64))
            assert demo.attrs["seed"] == episode.seed


def test_robomimic_reads_the_export(exported):
    if os.environ.get("STAGEGYM_REQUIRE_ALL") == "1":  # CI: `make setup` installs it
        import robomimic.utils.dataset  # noqa: F401
    else:
        pytest.importorskip("robomimic.utils.dataset")
    import robomimic.utils.obs_utils as obs_utils
    import torch
    from robomimic.envs.env_base import EnvType
    from robomimic.utils.dataset import SequenceDataset

    try:
        from robomimic.utils.file_utils import get_env_metadata_from_dataset
    except (ImportError, RuntimeError):
        # file_utils imports robomimic's models, hence torchvision, and PyPI's torchvision
        # does not load beside a CPU build of torch; the function is one line, mirrored here
        def get_env_metadata_from_dataset(path):
            with h5py.File(path, "r") as f:
                return json.loads(f["data"].attrs["env_args"])

    meta = get_env_metadata_from_dataset(str(exported))
    assert meta["type"] == EnvType.GYM_TYPE and meta["env_name"] == TOY
    obs_utils.initialize_obs_utils_with_obs_specs(
        {"obs": {"low_dim": ["proprio"], "rgb": ["rgb_top"]}}
    )
    lengths = check_robomimic_layout(exported, ["proprio", "rgb_top"])
    with h5py.File(exported, "r") as f:
        train = [n.decode() for n in f["mask/train"][:]]
    dataset = SequenceDataset(
        str(exported),
        obs_keys=("proprio", "rgb_top"),
        dataset_keys=("actions", "rewards", "dones"),
        seq_length=4,
        filter_by_attribute="train",
        hdf5_cache_mode="low_dim",
    )
    assert len(dataset) == sum(lengths[n] for n in train)
    batch = next(iter(torch.utils.data.DataLoader(dataset, batch_size=5, shuffle=True)))
    assert batch["actions"].shape == (5, 4, 3)
    assert batch["rewards"].shape == batch["dones"].shape == (5, 4)
    assert batch["obs"]["rgb_top"].shape == batch["next_obs"]["rgb_top"].shape == (5, 4, 24, 24, 3)
    assert batch["obs"]["proprio"].shape == (5, 4, 5)


def test_cli_export_robomimic(toy_compact, tmp_path, capsys):
    out = tmp_path / "cli.hdf5"
    args = ["demos", "export-robomimic", str(toy_compact), str(out), "--image-size", "16"]
    assert main([*args, "--valid-fraction", "0", "--quiet"]) == 0
    assert f"wrote robomimic dataset {out}" in capsys.readouterr().out
    check_robomimic_layout(out, ["proprio", "rgb_top", "rgb_hand"])
    with h5py.File(out, "r") as f:
        assert len(f["mask/train"]) == 2 and len(f["mask/valid"]) == 0
        assert f["data/demo_0/obs/rgb_hand"].shape[1:] == (16, 16, 3)


def test_export_robomimic_refuses_a_bad_fraction(toy_compact, tmp_path, capsys):
    with pytest.raises(ValueError, match=r"valid_fraction must be in \[0, 1\), got 1.0"):
        export_robomimic(toy_compact, tmp_path / "x.hdf5", valid_fraction=1.0)
    with pytest.raises(SystemExit) as exit_info:
        main(
            [
                "demos",
                "export-robomimic",
                str(toy_compact),
                str(tmp_path / "x.hdf5"),
                "--valid-fraction",
                "1",
            ]
        )
    assert exit_info.value.code == 2
    assert "--valid-fraction: must be in [0, 1), got 1" in capsys.readouterr().err
    assert not (tmp_path / "x.hdf5").exists()


def test_export_robomimic_to_a_full_disk_is_one_line_and_leaves_nothing(
    toy_compact, tmp_path, monkeypatch, capsys
):
    """HDF5 writes that hit a full disk segfaulted; the export checks before each demo."""
    import hashlib
    import shutil

    full = tmp_path / "full"
    full.mkdir()
    out = full / "out.hdf5"
    before = hashlib.sha256(toy_compact.read_bytes()).hexdigest()
    real, asked = shutil.disk_usage, []

    def disk_usage(path):
        usage = real(path)
        if os.fspath(path) != os.fspath(full):
            return usage  # the render cache's disk has room
        asked.append(path)
        return usage._replace(free=usage.free if len(asked) == 1 else 100)  # room for demo_0

    monkeypatch.setattr(shutil, "disk_usage", disk_usage)
    args = ["demos", "export-robomimic", str(toy_compact), str(out), "--image-size", "16"]
    assert main([*args, "--quiet"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: No space left on device: {out} ")
    assert "data/demo_1" in lines[0]
    assert list(full.iterdir()) == []  # no output, no .partial
    assert hashlib.sha256(toy_compact.read_bytes()).hexdigest() == before


@pytest.mark.parametrize(
    ("obs_mode", "keys"),
    [
        ("state", ["proprio", "state"]),
        ("rgb", ["proprio", "rgb_hand", "rgb_top"]),
        ("rgb+state", ["proprio", "rgb_hand", "rgb_top", "state"]),
    ],
)
def test_cli_export_robomimic_obs_mode_picks_the_observations(
    obs_mode, keys, toy_compact, tmp_path, capsys
):
    out = tmp_path / f"{obs_mode}.hdf5"
    args = ["demos", "export-robomimic", str(toy_compact), str(out), "--image-size", "16"]
    assert main([*args, "--obs-mode", obs_mode, "--quiet"]) == 0
    assert f"wrote robomimic dataset {out}" in capsys.readouterr().out
    check_robomimic_layout(out, keys)
    ours = load(toy_compact, obs_mode=obs_mode, image_size=16)
    with h5py.File(out, "r") as f:
        for episode in ours:
            demo = f[f"data/demo_{episode.index}"]
            assert sorted(demo["obs"]) == sorted(demo["next_obs"]) == keys
            for key in keys:
                rows = episode.observations[key]
                np.testing.assert_array_equal(demo[f"obs/{key}"][()], rows[:-1])
        assert json.loads(f["data"].attrs["env_args"])["env_kwargs"]["obs_mode"] == obs_mode


def test_cli_export_robomimic_refuses_an_unknown_obs_mode(toy_compact, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["demos", "export-robomimic", str(toy_compact), str(tmp_path / "x.hdf5"),
              "--obs-mode", "depth"])  # fmt: skip
    assert exit_info.value.code == 2
    assert "invalid choice: 'depth'" in capsys.readouterr().err
