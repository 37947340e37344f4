"""A corpus of broken demo files, built into a folder on demand (no binary files committed).

Each builder writes one file and returns its path; :data:`CASES` pairs it with the error a
reader must give. The files are small synthetic ones (a few steps, zero images) written with
:class:`~stagegym.demos.DemoWriter` for the toy task's spaces, then damaged with h5py or by
hand, so building the whole corpus takes well under a second and needs no simulator.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import h5py
import numpy as np

import stagegym  # noqa: F401 - registers the ids
from stagegym.demos import DemoError, DemoFormatError, DemoMismatchError, DemoWriter, Episode

from .helpers import TOY

__all__ = ["CASES", "BadFile", "synthetic_episode", "write_synthetic"]

#: steps per synthetic episode: enough for every dataset to have rows, small enough to be fast
STEPS = 5


def synthetic_episode(env: gym.Env, seed: int, steps: int = STEPS) -> Episode:
    """An episode of ``steps`` zero actions with all-zero observations of ``env``'s spaces."""
    obs = {
        key: np.zeros((steps + 1, *space.shape), space.dtype)
        for key, space in env.observation_space.spaces.items()
    }
    return Episode(
        observations=obs,
        actions=np.zeros((steps, *env.action_space.shape), np.float32),
        rewards=np.zeros(steps, np.float32),
        terminations=np.zeros(steps, bool),
        truncations=np.eye(1, steps, steps - 1, dtype=bool)[0],
        seed=seed,
        success=False,
        max_stage=0,
        states=np.zeros((steps + 1, 4), np.float64),
    )


def write_synthetic(
    path: Path, seeds: list[int], *, env_id: str = TOY, mode: str = "a", env: gym.Env | None = None
) -> Path:
    """Write one synthetic episode per seed to ``path`` with the toy task's header (or
    ``env_id`` in its place, for a file that claims another task)."""
    env = env or gym.make(TOY)
    writer = DemoWriter.for_env(path, env, env_id=env_id, env_kwargs={}, source="test", mode=mode)
    for seed in seeds:
        writer.add_episode(synthetic_episode(env, seed))
    writer.commit()
    return path


def _good(folder: Path, name: str = "good.hdf5") -> Path:
    return write_synthetic(folder / name, [0, 1], mode="w")


def _edit(folder: Path, name: str, edit: Callable[[h5py.File], None]) -> Path:
    path = _good(folder, name)
    with h5py.File(path, "a") as f:
        edit(f)
    return path


def _replace(f: h5py.File, name: str, data: np.ndarray) -> None:
    del f[name]
    f[name] = data


def truncated(folder: Path) -> Path:
    path = _good(folder, "truncated.hdf5")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    return path


def missing_dataset(folder: Path) -> Path:
    return _edit(folder, "missing-dataset.hdf5", lambda f: f.__delitem__("data/demo_1/rewards"))


def wrong_version(folder: Path) -> Path:
    return _edit(
        folder, "wrong-version.hdf5", lambda f: f.attrs.__setitem__("format_version", "abc")
    )


def newer_version(folder: Path) -> Path:
    return _edit(folder, "newer-version.hdf5", lambda f: f.attrs.__setitem__("format_version", 99))


def nan_actions(folder: Path) -> Path:
    def edit(f: h5py.File) -> None:
        actions = f["data/demo_1/actions"][()]
        actions[2, 0] = np.nan
        _replace(f, "data/demo_1/actions", actions)

    return _edit(folder, "nan-actions.hdf5", edit)


def wrong_action_shape(folder: Path) -> Path:
    # the header's action space is (3,); every episode stores 2 columns
    def edit(f: h5py.File) -> None:
        for name in f["data"]:
            _replace(f, f"data/{name}/actions", np.zeros((STEPS, 2), np.float32))

    return _edit(folder, "wrong-action-shape.hdf5", edit)


def odd_episode(folder: Path) -> Path:
    # one episode unlike the others: sample() would stack it into a bare numpy error
    return _edit(
        folder,
        "odd-episode.hdf5",
        lambda f: _replace(f, "data/demo_1/actions", np.zeros((STEPS, 2), np.float32)),
    )


def wrong_obs_dtype(folder: Path) -> Path:
    return _edit(
        folder,
        "wrong-obs-dtype.hdf5",
        lambda f: _replace(f, "data/demo_0/obs/proprio", np.zeros((STEPS + 1, 5), np.float64)),
    )


def other_task(folder: Path) -> Path:
    return write_synthetic(folder / "other-task.hdf5", [0], env_id="StageGym/PickPlace-v0")


def zero_bytes(folder: Path) -> Path:
    path = folder / "zero-bytes.hdf5"
    path.write_bytes(b"")
    return path


def text_file(folder: Path) -> Path:
    path = folder / "text.hdf5"
    path.write_text("episode,seed,actions\n0,0,[0 0 0]\n")
    return path


@dataclass(frozen=True)
class BadFile:
    """One broken file: how to build it and the error a reader must give for it."""

    build: Callable[[Path], Path]
    error: type[DemoError]
    message: str
    """A regex fragment the message must contain (besides the path)."""

    @property
    def name(self) -> str:
        return self.build.__name__


CASES = [
    BadFile(truncated, DemoFormatError, r"truncated HDF5 file, it ends early"),
    BadFile(missing_dataset, DemoFormatError, r"data/demo_1: missing dataset\(s\) \['rewards'\]"),
    BadFile(wrong_version, DemoFormatError, r"invalid format_version 'abc', expected an integer"),
    BadFile(newer_version, DemoFormatError, r"format_version 99 is newer than this StageGym"),
    BadFile(nan_actions, DemoFormatError, r"data/demo_1/actions has 1 non-finite value.*row 2"),
    BadFile(
        wrong_action_shape,
        DemoFormatError,
        r"data/demo_0/actions has shape \(5, 2\), the header's action space needs \(5, 3\)",
    ),
    BadFile(
        odd_episode,
        DemoFormatError,
        r"data/demo_1/actions has shape \(5, 2\), the header's action space needs \(5, 3\)",
    ),
    BadFile(
        wrong_obs_dtype,
        DemoFormatError,
        r"data/demo_0/obs/proprio has dtype float64, the header's observation space says "
        r"float32",
    ),
    BadFile(
        other_task,
        DemoMismatchError,
        r"env id: file 'StageGym/PickPlace-v0', env 'StageGym/ToyPickPlace-v0'",
    ),
    BadFile(zero_bytes, DemoFormatError, r"the file is empty"),
    BadFile(text_file, DemoFormatError, r"not an HDF5 file \(first bytes b'episode,'\)"),
]
