"""The corpus of broken demo files (``bad_files.py``): each gives its named error, naming the
file, from the way a user meets a file (``load`` then ``validate`` against the task's env)."""

from __future__ import annotations

import re

import gymnasium as gym
import pytest

from stagegym.demos import load

from .bad_files import CASES, BadFile, write_synthetic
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
