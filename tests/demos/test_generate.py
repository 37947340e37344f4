"""Demo generation, expert reports, shipping and the manifest."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

from stagegym.demos import DemoFormatError, DemoNotFoundError, load
from stagegym.demos.generate import evaluate_expert, generate, ship
from stagegym.demos.manifest import read_manifest, shipped_path

from .helpers import TOY


def test_generate_successful_only_with_distinct_seeds(tmp_path):
    result = generate(TOY, 4, out=tmp_path / "g.hdf5", seed=10, progress=False)
    ds = load(tmp_path / "g.hdf5")
    assert ds.seeds == [10, 11, 12, 13] == result.kept_seeds
    assert ds.source == "toy-scripted" and ds.successes.all()
    assert not ds.has_images and ds.has_states  # compact by default
    first = {tuple(ep.observations["state"][0]) for ep in ds}
    assert len(first) == 4  # randomised initial states


def test_generate_with_images(tmp_path):
    generate(TOY, 1, out=tmp_path / "g.hdf5", images=True, progress=False)
    load(tmp_path / "g.hdf5").validate(gym.make(TOY))


def test_generate_fails_loudly_when_expert_fails(tmp_path, monkeypatch):
    from stagegym.experts import toy

    monkeypatch.setattr(toy.ToyExpert, "act", lambda self, env, obs: env.action_space.sample())
    with pytest.raises(RuntimeError, match=r"only 0 of 2 episodes succeeded in 3 attempts"):
        generate(TOY, 2, out=tmp_path / "g.hdf5", max_attempts=3, progress=False)


def test_a_demo_succeeds_when_it_reaches_success(tmp_path, monkeypatch):
    """Generation counts and keeps the episodes that reached success at some step (the file's
    ``success``), also those the expert lost before the horizon (``final_success`` False)."""
    from stagegym.experts import toy

    expert_act = toy.ToyExpert.act

    def reset(self, env):
        self.placed = False

    def carry_away_once_placed(self, env, obs):
        self.placed = self.placed or env._sim_evaluate()["success"]
        if not self.placed:
            return expert_act(self, env, obs)
        away = -np.sign(env._goal)
        return np.array([away[0], away[1], 1.0], np.float32)

    monkeypatch.setattr(toy.ToyExpert, "reset", reset)
    monkeypatch.setattr(toy.ToyExpert, "act", carry_away_once_placed)
    result = generate(TOY, 2, out=tmp_path / "g.hdf5", seed=3, progress=False)
    ds = load(tmp_path / "g.hdf5")
    assert result.kept_seeds == ds.seeds == [3, 4] and result.success_rate == 1.0
    assert ds.successes.all() and not any(ep.attrs["final_success"] for ep in ds)
    assert evaluate_expert(TOY, 2, seed=3, progress=False).success_rate == 1.0


def test_evaluate_expert():
    result = evaluate_expert(TOY, 5, progress=False)
    assert result.attempts == 5 and result.success_rate == 1.0


def test_ship_writes_file_and_manifest(tmp_path, monkeypatch):
    monkeypatch.setenv("STAGEGYM_DATASETS", str(tmp_path))
    with pytest.raises(DemoNotFoundError, match="no shipped demos for StageGym/ToyPickPlace-v0"):
        load(TOY, render=False)
    (result,) = ship([TOY], progress=False)
    entry = read_manifest(tmp_path)["datasets"][TOY]
    assert entry["file"] == "ToyPickPlace.hdf5" and entry["count"] == 10
    assert entry["seeds"] == result.kept_seeds and entry["replay_reproduces"] == "10/10"
    assert shipped_path(TOY) == tmp_path / "ToyPickPlace.hdf5"
    assert len(load(TOY, render=False)) == 10
    ship(progress=False)  # no ids: every task in the manifest
    with open(tmp_path / "ToyPickPlace.hdf5", "ab") as fh:
        fh.write(b"tampered")
    with pytest.raises(DemoFormatError, match="sha256 differs"):
        load(TOY, render=False)
    (tmp_path / "ToyPickPlace.hdf5").unlink()
    with pytest.raises(DemoNotFoundError, match=r"listed in the manifest .* but missing"):
        load(TOY, render=False)
    (tmp_path / "manifest.json").write_text("{not json")
    with pytest.raises(DemoFormatError, match=r"manifest\.json: not valid JSON"):
        load(TOY, render=False)


def test_shipped_manifest_is_consistent():
    """The committed manifest: every entry's file exists with the recorded hash and count."""
    for task, entry in read_manifest()["datasets"].items():
        ds = load(task, render=False)
        assert len(ds) == entry["count"] and ds.successes.all()
        assert ds.seeds == entry["seeds"]
        assert json.loads(json.dumps(ds.env_kwargs)) == entry["env_kwargs"]
