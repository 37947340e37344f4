"""The corpus of broken demo files (``bad_files.py``): each gives its named error, naming the
file, from the way a user meets a file (``load`` then ``validate`` against the task's env)."""

from __future__ import annotations

import re
import sys

import gymnasium as gym
import h5py
import pytest

from stagegym.cli import main
from stagegym.demos import DemoDataset, DemoFormatError, load

from .bad_files import (
    CASES,
    BadFile,
    deep_env_kwargs,
    external_storage,
    huge_action_space,
    huge_num_stages,
    module_env_id,
    write_synthetic,
)
from .helpers import TOY


@pytest.fixture(scope="module")
def toy_env():
    env = gym.make(TOY)
    yield env
    env.close()


def test_the_undamaged_file_passes(tmp_path, toy_env):
    ds = load(write_synthetic(tmp_path / "good.hdf5", [0, 1]))
    ds.validate(toy_env)
    assert ds.sample(2, horizon=2)["actions"].shape == (2, 2, 3)


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_bad_file_gives_its_error(case: BadFile, tmp_path, toy_env):
    path = case.build(tmp_path)
    with pytest.raises(case.error) as caught:
        load(path).validate(toy_env)
    message = str(caught.value)
    assert message.startswith(str(path)), message
    assert re.search(case.message, message), message


def test_a_module_env_id_imports_nothing(tmp_path, monkeypatch, capsys):
    # sg_helpers.py beside the file and on sys.path: gym.make("sg_helpers:...") would run it
    marker = tmp_path / "imported"
    (tmp_path / "sg_helpers.py").write_text(f"open({str(marker)!r}, 'w').close()\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.chdir(tmp_path)
    path = module_env_id(tmp_path)
    with pytest.raises(DemoFormatError, match="names a module to import"):
        load(path, image_size=32)
    assert main(["demos", "render", str(path), "--image-size", "32", "--quiet"]) == 2
    assert "names a module to import" in capsys.readouterr().err
    assert not marker.exists() and "sg_helpers" not in sys.modules


@pytest.mark.parametrize("build", [huge_action_space, deep_env_kwargs, huge_num_stages])
def test_inspect_refuses_a_header_that_asks_too_much(build, tmp_path, capsys):
    path = build(tmp_path)
    assert main(["demos", "inspect", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {path}: file attribute"), err


def test_an_outside_file_is_never_read(tmp_path):
    # the secret's bytes must not come back, whatever reads the file
    path = external_storage(tmp_path)
    with pytest.raises(DemoFormatError, match="external file"):
        DemoDataset(path)
    with h5py.File(path, "r") as f:  # the file does hold the secret: h5py reads it
        assert b"root:x:0:0" in f["data/demo_0/obs/proprio"][()].tobytes()
