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


# --- files that reach outside themselves: each would hand a reader another file's bytes ---

#: the shape and dtype of the toy task's obs/proprio in a synthetic episode
PROPRIO = ((STEPS + 1, 5), np.float32)


def _secret(folder: Path) -> Path:
    """A private file of the reader's (think ``/etc/passwd``) that a demo file must not read."""
    path = folder / "secret.txt"
    path.write_bytes(b"root:x:0:0:root:/root:/bin/bash\n" * 8)
    return path


def _secret_h5(folder: Path) -> Path:
    path = folder / "secret.h5"
    with h5py.File(path, "w") as f:
        f["proprio"] = np.full(*PROPRIO[:1], 7.0, PROPRIO[1])
    return path


def external_storage(folder: Path) -> Path:
    secret = _secret(folder)
    shape, dtype = PROPRIO
    size = int(np.prod(shape)) * np.dtype(dtype).itemsize

    def edit(f: h5py.File) -> None:
        del f["data/demo_0/obs/proprio"]
        f["data/demo_0/obs"].create_dataset(
            "proprio", shape, dtype, external=[(str(secret), 0, size)]
        )

    return _edit(folder, "external-storage.hdf5", edit)


def external_link(folder: Path) -> Path:
    secret = _secret_h5(folder)

    def edit(f: h5py.File) -> None:
        del f["data/demo_0/obs/proprio"]
        f["data/demo_0/obs/proprio"] = h5py.ExternalLink(str(secret), "/proprio")

    return _edit(folder, "external-link.hdf5", edit)


def soft_link_out(folder: Path) -> Path:
    # a soft link to a path of this file that leads out of it through an external link
    secret = _secret_h5(folder)

    def edit(f: h5py.File) -> None:
        del f["data/demo_0/obs/proprio"]
        f["elsewhere"] = h5py.ExternalLink(str(secret), "/")
        f["data/demo_0/obs/proprio"] = h5py.SoftLink("/elsewhere/proprio")

    return _edit(folder, "soft-link-out.hdf5", edit)


def virtual_dataset(folder: Path) -> Path:
    secret = _secret_h5(folder)
    shape, dtype = PROPRIO

    def edit(f: h5py.File) -> None:
        del f["data/demo_0/obs/proprio"]
        layout = h5py.VirtualLayout(shape=shape, dtype=dtype)
        layout[:] = h5py.VirtualSource(str(secret), "proprio", shape=shape)
        f["data/demo_0/obs"].create_virtual_dataset("proprio", layout)

    return _edit(folder, "virtual-dataset.hdf5", edit)


def module_env_id(folder: Path) -> Path:
    # Gymnasium's "module:id" form: gym.make would import sg_helpers.py first
    return _edit(
        folder,
        "module-env-id.hdf5",
        lambda f: f.attrs.__setitem__("env_id", "sg_helpers:StageGym/ToyPickPlace-v0"),
    )


def unknown_env_id(folder: Path) -> Path:
    return _edit(
        folder, "unknown-env-id.hdf5", lambda f: f.attrs.__setitem__("env_id", "Pendulum-v1")
    )


# --- headers that ask for more memory or stack than there is ---


def huge_action_space(folder: Path) -> Path:
    space = '{"type": "Box", "shape": [3000000000], "dtype": "float64", "low": -1, "high": 1}'
    return _edit(
        folder, "huge-action-space.hdf5", lambda f: f.attrs.__setitem__("action_space", space)
    )


def bool_action_space(folder: Path) -> Path:
    space = '{"type": "Box", "shape": [3], "dtype": "bool", "low": 0, "high": 1}'
    return _edit(
        folder, "bool-action-space.hdf5", lambda f: f.attrs.__setitem__("action_space", space)
    )


def deep_env_kwargs(folder: Path) -> Path:
    deep = '{"a": ' * 100_000 + "1" + "}" * 100_000
    return _edit(folder, "deep-env-kwargs.hdf5", lambda f: f.attrs.__setitem__("env_kwargs", deep))


def huge_num_stages(folder: Path) -> Path:
    return _edit(
        folder, "huge-num-stages.hdf5", lambda f: f.attrs.__setitem__("num_stages", 10**15)
    )


def huge_episode(folder: Path) -> Path:
    # chunked and never written: a few bytes on disk that read as 80 TB of actions
    def edit(f: h5py.File) -> None:
        group = f["data/demo_0"]
        steps = 10**12
        group.attrs["num_samples"] = steps
        for key in ("actions", "rewards", "terminations", "truncations", "obs/proprio"):
            old = group[key]
            rows = steps + 1 if key.startswith("obs") else steps
            shape, dtype = (rows, *old.shape[1:]), old.dtype
            del group[key]
            group.create_dataset(key, shape, dtype, chunks=(1024, *shape[1:]))

    return _edit(folder, "huge-episode.hdf5", edit)


# --- values out of range (the toy task has 2 stages and actions in [-1, 1]) ---


def _set_rewards(value: float, name: str) -> Callable[[Path], Path]:
    def build(folder: Path) -> Path:
        def edit(f: h5py.File) -> None:
            rewards = f["data/demo_1/rewards"][()]
            rewards[3] = value
            _replace(f, "data/demo_1/rewards", rewards)

        return _edit(folder, f"{name}.hdf5", edit)

    build.__name__ = name.replace("-", "_")
    return build


reward_above_stages = _set_rewards(7.0, "reward-above-stages")
negative_reward = _set_rewards(-3.0, "negative-reward")


def max_stage_too_high(folder: Path) -> Path:
    return _edit(
        folder,
        "max-stage-too-high.hdf5",
        lambda f: f["data/demo_1"].attrs.__setitem__("max_stage", 99),
    )


def success_without_stages(folder: Path) -> Path:
    return _edit(
        folder,
        "success-without-stages.hdf5",
        lambda f: f["data/demo_1"].attrs.__setitem__("success", True),
    )


def max_stage_below_rewards(folder: Path) -> Path:
    def edit(f: h5py.File) -> None:
        rewards = f["data/demo_1/rewards"][()]
        rewards[3] = 1.0
        _replace(f, "data/demo_1/rewards", rewards)

    return _edit(folder, "max-stage-below-rewards.hdf5", edit)


def action_outside_space(folder: Path) -> Path:
    def edit(f: h5py.File) -> None:
        actions = f["data/demo_1/actions"][()]
        actions[2, 1] = 1e6
        _replace(f, "data/demo_1/actions", actions)

    return _edit(folder, "action-outside-space.hdf5", edit)


def negative_seed(folder: Path) -> Path:
    return _edit(
        folder, "negative-seed.hdf5", lambda f: f["data/demo_1"].attrs.__setitem__("seed", -7)
    )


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
    BadFile(
        external_storage,
        DemoFormatError,
        r"refused.*/data/demo_0/obs/proprio stores its data in external file\(s\) \[.*secret",
    ),
    BadFile(
        external_link,
        DemoFormatError,
        r"refused.*/data/demo_0/obs/proprio is an external link to /proprio in .*secret\.h5",
    ),
    BadFile(soft_link_out, DemoFormatError, r"refused.*/elsewhere is an external link"),
    BadFile(
        virtual_dataset,
        DemoFormatError,
        r"refused.*/data/demo_0/obs/proprio is a virtual dataset mapping file\(s\) \[.*secret",
    ),
    BadFile(
        module_env_id,
        DemoFormatError,
        r"env_id 'sg_helpers:StageGym/ToyPickPlace-v0' names a module to import",
    ),
    BadFile(unknown_env_id, DemoFormatError, r"env_id 'Pendulum-v1' is not a registered"),
    BadFile(
        huge_action_space,
        DemoFormatError,
        r"'action_space': Box shape \[3000000000\] has 3000000000 elements, more than",
    ),
    BadFile(deep_env_kwargs, DemoFormatError, r"'env_kwargs': JSON nested deeper than 32 levels"),
    BadFile(
        huge_num_stages,
        DemoFormatError,
        r"'num_stages': 1000000000000000 is not in 1 \.\. 1000",
    ),
    BadFile(
        huge_episode,
        DemoFormatError,
        r"data/demo_0: num_samples 1000000000000 is not in 0 \.\. 10000000",
    ),
    BadFile(
        reward_above_stages,
        DemoFormatError,
        r"data/demo_1/rewards has 1 value\(s\) that are not stage rewards in 0\.\.2 .*first 7 at "
        r"row 3",
    ),
    BadFile(
        negative_reward,
        DemoFormatError,
        r"data/demo_1/rewards has 1 value\(s\) that are not stage rewards.*first -3 at row 3",
    ),
    BadFile(
        max_stage_too_high,
        DemoFormatError,
        r"data/demo_1: max_stage 99 is not in 0 \.\. 2 \(num_stages\)",
    ),
    BadFile(
        success_without_stages,
        DemoFormatError,
        r"data/demo_1: success is True but max_stage is 0 of 2",
    ),
    BadFile(
        max_stage_below_rewards,
        DemoFormatError,
        r"data/demo_1: max_stage is 0 but the rewards reach 1",
    ),
    BadFile(
        action_outside_space,
        DemoFormatError,
        r"data/demo_1/actions has 1 value\(s\) outside the action space's bounds, first 1e\+06 "
        r"at row 2 \(bounds -1 \.\. 1\)",
    ),
    BadFile(
        bool_action_space,
        DemoFormatError,
        r"the action space has dtype bool; demo actions are float32, so the space must be of "
        r"real numbers \(not bool or complex\)",
    ),
    BadFile(
        negative_seed,
        DemoFormatError,
        r"data/demo_1: seed -7 cannot be stored in a demo file",
    ),
]
