"""Shared fixtures: toy-task demo files recorded once per test run."""

from __future__ import annotations

from pathlib import Path

import pytest

from .helpers import record


@pytest.fixture(scope="session")
def toy_file(tmp_path_factory) -> Path:
    """Three expert episodes with images (64 px, both cameras) and states."""
    return record(tmp_path_factory.mktemp("demos") / "toy.hdf5", [0, 1, 2])


@pytest.fixture(scope="session")
def toy_compact(tmp_path_factory) -> Path:
    """Two expert episodes recorded compact (no observations: states, actions, rewards)."""
    return record(
        tmp_path_factory.mktemp("demos") / "compact.hdf5",
        [5, 6],
        make_kwargs={"obs_mode": "state", "cameras": ()},
        record_observations=False,
    )


@pytest.fixture(autouse=True)
def _private_cache(tmp_path, monkeypatch):
    # rendered files must never land in the user's real cache during tests
    monkeypatch.setenv("STAGEGYM_CACHE", str(tmp_path / "cache"))
