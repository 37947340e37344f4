"""Reading demo files: :class:`DemoDataset` of :class:`Episode` objects, validation against
an env and seeded sampling of fixed-length slices for training. :func:`load` (in
:mod:`stagegym.demos.loading`) opens one from a path or a task id.

One vocabulary throughout, the file's (robomimic's and Minari's plural names): an
:class:`Episode` has ``observations``, ``actions``, ``rewards``; a batch of slices
(:meth:`DemoDataset.sample`, :meth:`DemoDataset.slices`, a DataLoader over
:meth:`DemoDataset.torch_dataset`) has one entry per observation key, ``actions``,
``rewards``, ``stage_labels``, ``episodes`` and ``starts``.

Low-dimensional arrays (actions, rewards, proprio, states) are read into memory when first
needed; images stay in the file and are read per slice, so a dataset of many camera frames
never has to fit in memory (pass ``in_memory=True`` when it does and speed matters).
"""

from __future__ import annotations

import contextlib
import os
from collections import Counter
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, overload

import numpy as np
from gymnasium import spaces

from stagegym.core import is_image_key
from stagegym.demos.episode import Episode, stage_labels
from stagegym.demos.format import (
    MAX_EPISODE_STEPS,
    MAX_LOWDIM_BYTES,
    MAX_STAGES,
    REQUIRED_EPISODE_ATTRS,
    check_env_id,
    check_seed,
    load_header_json,
    open_demo_file,
    space_from_json,
)
from stagegym.errors import DemoFormatError, DemoMismatchError
from stagegym.extras import require
from stagegym.sampling import sample_slices

if TYPE_CHECKING:
    from stagegym.demos.torch_dataset import SliceDataset

__all__ = ["DemoDataset"]

_EPISODE_DATASETS = ("actions", "rewards", "terminations", "truncations")


class DemoDataset:
    """The episodes of one demo file (see ``stagegym/datasets/README.md`` for the layout).

    ``len(ds)`` is the number of episodes; ``ds[i]`` and iteration give :class:`Episode`
    objects; :meth:`sample` draws ``(batch, horizon)`` slices for training, :meth:`slices`
    reads given ones and :meth:`torch_dataset` is a ``torch.utils.data.Dataset`` of every
    slice; :meth:`validate` checks the file against an env. The file is opened lazily and
    reopened after pickling or in a forked process, so a dataset can be handed to worker
    processes.

    Example:
        >>> from stagegym.demos import load
        >>> ds = load("StageGym/ToyPickPlace-v0", seed=0)  # rendered on first use, then cached
        >>> batch = ds.sample(4, horizon=3)
        >>> batch["proprio"].shape, batch["actions"].shape, batch["rewards"].shape
        ((4, 4, 5), (4, 3, 3), (4, 3))
        >>> sorted(k for k in batch if k not in ds.obs_keys)
        ['actions', 'episodes', 'rewards', 'stage_labels', 'starts']
    """

    def __init__(
        self, path: str | os.PathLike[str], *, in_memory: bool = False, seed: int | None = None
    ) -> None:
        self.path = Path(path)
        self._file: Any = None
        self._file_pid = os.getpid()
        self._handles: dict[tuple[int, str], Any] = {}
        self._rng = np.random.default_rng(seed)
        f = self._open()
        try:
            self._read_header(f.attrs)
        except (KeyError, ValueError, TypeError) as exc:
            self.close()
            if isinstance(exc, DemoFormatError):
                raise
            raise DemoFormatError(f"{self.path}: unreadable file attributes ({exc})") from exc
        self._names = self._episode_names(f)
        self._meta = [self._episode_meta(f, name) for name in self._names]
        self._check_state_widths(f)
        self._lowdim: list[dict[str, np.ndarray]] | None = None
        self._images: list[dict[str, np.ndarray]] | None = None
        if in_memory:
            self._read_images()

    def _read_images(self) -> None:
        """Read every episode's images into memory (``in_memory=True``)."""
        self._images = [
            {k: self._read(f"{n}/obs/{k}") for k in self.image_keys} for n in self._names
        ]

    def _read_header(self, attrs: Any) -> None:
        """The file attributes, each checked before it is used: JSON size and depth, space
        shapes, the stage count and the env id (:data:`~stagegym.demos.format.MAX_STAGES`
        and friends)."""

        def bad(name: str, problem: Any) -> DemoFormatError:
            return DemoFormatError(f"{self.path}: file attribute {name!r}: {problem}")

        self.format_version = int(attrs["format_version"])
        self.env_id = check_env_id(self.path, _text(attrs["env_id"]))
        try:
            self.env_kwargs: dict[str, Any] = load_header_json(_text(attrs["env_kwargs"]), "")
        except ValueError as exc:
            raise bad("env_kwargs", exc) from None
        if not isinstance(self.env_kwargs, dict):
            raise bad("env_kwargs", f"expected a JSON object, not {_short(self.env_kwargs)}")
        raw = attrs["num_stages"]
        if isinstance(raw, bool | np.bool_) or not isinstance(raw, int | np.integer):
            raise bad("num_stages", f"expected an integer, not {_short(_plain(raw))}")
        self.num_stages = int(raw)
        if not 1 <= self.num_stages <= MAX_STAGES:
            raise bad("num_stages", f"{self.num_stages} is not in 1 .. {MAX_STAGES}")
        self.source = _text(attrs["source"])
        self.created = _text(attrs["created"])
        for name in ("observation_space", "action_space"):
            try:
                space = space_from_json(_text(attrs[name]))
            except (ValueError, TypeError, KeyError) as exc:
                raise bad(name, exc) from None
            setattr(self, name, space)
        if not isinstance(self.observation_space, spaces.Dict):
            raise bad("observation_space", "expected a Dict space")
        self.compact = bool(attrs.get("compact", False))

    # ------------------------------------------------------------------ file access
    def _open(self) -> Any:
        if self._file is not None and self._file_pid != os.getpid():
            # a forked child (a DataLoader worker) inherits the parent's HDF5 handles, which
            # HDF5 does not support using from two processes: the child opens its own
            self._file, self._handles = None, {}
        if self._file is None:
            self._file = open_demo_file(self.path)
            self._file_pid = os.getpid()
        return self._file

    def close(self) -> None:
        """Close the file handle (it reopens on next use)."""
        self._handles = {}
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> DemoDataset:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_file"] = None  # h5py handles cannot be pickled; reopened on use
        state["_handles"] = {}
        return state

    def __del__(self) -> None:
        # interpreter shutdown may already have torn h5py down
        with contextlib.suppress(Exception):
            self.close()

    def _dataset(self, index: int, key: str) -> Any:
        """The h5py dataset of ``obs/key`` of episode ``index`` (handles cached: looking a
        path up in HDF5 costs as much as reading a small image)."""
        f = self._open()  # first: in a forked process it drops the inherited handles
        handle = self._handles.get((index, key))
        if handle is None:
            name = f"{self._meta[index]['name']}/obs/{key}"
            try:
                handle = f["data"][name]
            except KeyError as exc:
                raise DemoFormatError(f"{self.path}: missing dataset data/{name}") from exc
            self._handles[(index, key)] = handle
        return handle

    def _read(self, name: str, sel: Any = ()) -> np.ndarray:
        try:
            values = np.asarray(self._open()["data"][name][sel])
        except KeyError as exc:
            raise DemoFormatError(f"{self.path}: missing dataset data/{name}") from exc
        except OSError as exc:  # h5py raises OSError for unreadable (corrupt) chunks
            raise DemoFormatError(
                f"{self.path}: data/{name} cannot be read, the file is corrupt ({exc})"
            ) from exc
        # Every read of float data is checked: NaN or inf in actions, rewards or states would
        # otherwise travel silently into training batches. The cost is one pass over data
        # just read from the file; images (uint8) need none.
        if values.dtype.kind == "f":
            bad = ~np.isfinite(values)
            if bad.any():
                first = np.unravel_index(int(np.argmax(bad)), bad.shape)
                raise DemoFormatError(
                    f"{self.path}: data/{name} has {int(bad.sum())} non-finite value(s) "
                    f"(NaN or inf), first at row {int(first[0]) if first else 0}"
                )
        return values

    def _episode_names(self, f: Any) -> list[str]:
        names = []
        for name in f["data"]:
            prefix, _, index = name.partition("_")
            if prefix != "demo" or not index.isdigit():
                raise DemoFormatError(
                    f"{self.path}: unexpected group data/{name} (expected demo_<i>)"
                )
            names.append(name)
        return sorted(names, key=lambda n: int(n.split("_")[1]))

    def _episode_meta(self, f: Any, name: str) -> dict[str, Any]:
        where = f"{self.path}: data/{name}"
        try:
            group = f["data"][name]
            missing = [a for a in REQUIRED_EPISODE_ATTRS if a not in group.attrs]
            if missing:
                raise DemoFormatError(f"{where}: missing attribute(s) {missing}")
            t = self._check_episode_attrs(where, group.attrs)
            lengths = {k: group[k].shape[0] for k in _EPISODE_DATASETS if k in group}
            absent = [k for k in _EPISODE_DATASETS if k not in group]
            if absent or ("obs" not in group and not self.compact):
                raise DemoFormatError(f"{where}: missing dataset(s) {absent or ['obs']}")
            if self.compact and "states" not in group:
                raise DemoFormatError(f"{where}: a compact file needs states (none stored)")
            for key in [] if self.compact else self.observation_space.spaces:
                if key not in group["obs"]:
                    raise DemoFormatError(f"{where}: missing obs/{key}")
                lengths[f"obs/{key}"] = group["obs"][key].shape[0] - 1
            if "states" in group:
                lengths["states"] = group["states"].shape[0] - 1
        except OSError as exc:
            raise DemoFormatError(f"{where}: cannot be read, the file is corrupt ({exc})") from exc
        wrong = {k: n for k, n in lengths.items() if n != t}
        if wrong:
            detail = ", ".join(
                f"{k} has {n + 1 if k.startswith(('obs', 'states')) else n} rows"
                for k, n in wrong.items()
            )
            raise DemoFormatError(f"{where}: num_samples is {t} but {detail}")
        self._check_layout(where, group, t)
        attrs = {k: _plain(v) for k, v in group.attrs.items()}
        return {"name": name, "num_samples": t, "has_states": "states" in group, **attrs}

    def _check_episode_attrs(self, where: str, attrs: Any) -> int:
        """``num_samples`` after checking the episode's attributes: ``num_samples`` in
        ``0 .. MAX_EPISODE_STEPS``, ``seed`` as the writer requires, ``max_stage`` in
        ``0..N`` and ``success`` a bool consistent with it (success is reaching stage N)."""
        values = {k: _plain(attrs[k]) for k in REQUIRED_EPISODE_ATTRS}
        for key in ("num_samples", "max_stage"):
            value = values[key]
            if isinstance(value, bool) or not isinstance(value, int):
                raise DemoFormatError(f"{where}: {key} {_short(value)} is not an integer")
        t, stage = values["num_samples"], values["max_stage"]
        if not 0 <= t <= MAX_EPISODE_STEPS:
            raise DemoFormatError(f"{where}: num_samples {t} is not in 0 .. {MAX_EPISODE_STEPS}")
        try:
            check_seed(values["seed"], where, allow_unknown=True)
        except ValueError as exc:
            raise DemoFormatError(str(exc)) from None
        if not 0 <= stage <= self.num_stages:
            raise DemoFormatError(
                f"{where}: max_stage {stage} is not in 0 .. {self.num_stages} (num_stages)"
            )
        success = values["success"]
        if not isinstance(success, bool) and success not in (0, 1):
            raise DemoFormatError(f"{where}: success {_short(success)} is not a bool")
        if bool(success) != (stage == self.num_stages):
            raise DemoFormatError(
                f"{where}: success is {bool(success)} but max_stage is {stage} of "
                f"{self.num_stages} (success is reaching the last stage)"
            )
        return t

    def _check_layout(self, where: str, group: Any, t: int) -> None:
        """Shapes and dtypes of one episode against the header, from HDF5 metadata only (no
        data read): a file of an odd episode fails here, not as a numpy error in a batch."""
        action = "the header's action space"
        # key -> (shape, whose, dtype wanted: exact, or a kind "f" float / "b" bool-like)
        expected: dict[str, tuple[tuple[int, ...], str, str]] = {
            "actions": ((t, *self.action_space.shape), action, "float32"),
            "rewards": ((t,), "the format", "f"),
            "terminations": ((t,), "the format", "b"),
            "truncations": ((t,), "the format", "b"),
        }
        if not self.compact:
            for key, space in self.observation_space.spaces.items():
                expected[f"obs/{key}"] = (
                    (t + 1, *space.shape),
                    "the header's observation space",
                    np.dtype(space.dtype).name,
                )
        for key, (shape, whose, want) in expected.items():
            dataset = group[key]
            if dataset.shape != shape:
                raise DemoFormatError(
                    f"{where}/{key} has shape {dataset.shape}, {whose} needs {shape}"
                )
            dtype = dataset.dtype
            nbytes = int(np.prod(shape, dtype=object)) * dtype.itemsize
            if not is_image_key(key.removeprefix("obs/")) and nbytes > MAX_LOWDIM_BYTES:
                raise DemoFormatError(
                    f"{where}/{key} has shape {dataset.shape} ({nbytes} bytes), more than "
                    f"readers load at once ({MAX_LOWDIM_BYTES})"
                )
            if want == "f":
                ok, want = dtype.kind == "f", "a float dtype"
            elif want == "b":
                ok, want = dtype.kind in "biu", "bool"  # readers cast 0/1 integers too
            else:
                ok = dtype == np.dtype(want)
            if not ok:
                says = "says" if whose.startswith("the header") else "needs"
                raise DemoFormatError(f"{where}/{key} has dtype {dtype}, {whose} {says} {want}")
        if "states" in group:
            states = group["states"]
            if states.ndim != 2 or states.dtype.kind != "f":
                raise DemoFormatError(
                    f"{where}/states has shape {states.shape} and dtype {states.dtype}, the "
                    "format needs (T+1, D) float"
                )
            if states.shape[1] * (t + 1) * states.dtype.itemsize > MAX_LOWDIM_BYTES:
                raise DemoFormatError(
                    f"{where}/states has shape {states.shape}, more than readers load at once "
                    f"({MAX_LOWDIM_BYTES} bytes)"
                )

    def _check_state_widths(self, f: Any) -> None:
        # one simulator, one state size: an episode unlike the first cannot be replayed
        widths = [
            (m["name"], f["data"][m["name"]]["states"].shape[1])
            for m in self._meta
            if m["has_states"]
        ]
        for name, width in widths[1:]:
            if width != widths[0][1]:
                raise DemoFormatError(
                    f"{self.path}: data/{name}/states has {width} columns, "
                    f"data/{widths[0][0]}/states {widths[0][1]}"
                )

    # ------------------------------------------------------------------ summary properties
    def __len__(self) -> int:
        return len(self._names)

    def __repr__(self) -> str:
        return (
            f"DemoDataset({str(self.path)!r}, env_id={self.env_id!r}, episodes={len(self)}, "
            f"steps={self.total_steps}, source={self.source!r})"
        )

    @property
    def obs_keys(self) -> list[str]:
        return list(self.observation_space.spaces)

    @property
    def image_keys(self) -> list[str]:
        return [k for k in self.obs_keys if is_image_key(k)]

    @property
    def has_images(self) -> bool:
        return bool(self.image_keys) and not self.compact

    @property
    def has_observations(self) -> bool:
        """False for a compact file (states only; :func:`load` renders observations)."""
        return not self.compact

    @property
    def has_states(self) -> bool:
        return bool(self._meta) and all(m["has_states"] for m in self._meta)

    @property
    def lengths(self) -> np.ndarray:
        return np.array([m["num_samples"] for m in self._meta], dtype=np.int64)

    @property
    def total_steps(self) -> int:
        return int(self.lengths.sum())

    @property
    def seeds(self) -> list[int]:
        return [int(m["seed"]) for m in self._meta]

    @property
    def successes(self) -> np.ndarray:
        return np.array([bool(m["success"]) for m in self._meta], dtype=bool)

    @property
    def max_stages(self) -> np.ndarray:
        return np.array([int(m["max_stage"]) for m in self._meta], dtype=np.int64)

    def stage_histogram(self) -> dict[int, int]:
        """Max stage reached -> number of episodes, for every stage ``0..N``."""
        counts = Counter(self.max_stages.tolist())
        return {k: counts.get(k, 0) for k in range(self.num_stages + 1)}

    def env_kwargs_for(self, **overrides: Any) -> dict[str, Any]:
        """The ``gym.make`` kwargs the episodes were recorded with, updated by ``overrides``."""
        return {**self.env_kwargs, **overrides}

    def make_env(self, **overrides: Any) -> Any:
        """``gym.make`` the env the episodes were recorded in (``overrides`` update kwargs)."""
        import gymnasium as gym

        import stagegym  # noqa: F401 - registers the ids

        return gym.make(self.env_id, **self.env_kwargs_for(**overrides))

    # ------------------------------------------------------------------ episodes
    @overload
    def __getitem__(self, index: int) -> Episode: ...
    @overload
    def __getitem__(self, index: slice) -> list[Episode]: ...
    def __getitem__(self, index: int | slice) -> Episode | list[Episode]:
        """Episode ``index`` (negative counts from the end), or a list of them for a slice
        (``dataset[:3]``: the first three)."""
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(len(self)))]
        if not isinstance(index, (int, np.integer)) or isinstance(index, bool):
            raise TypeError(f"episode indices are integers or slices, not {type(index).__name__}")
        index = int(index)
        if not -len(self) <= index < len(self):
            raise IndexError(f"episode {index} out of range: {self.path} has {len(self)}")
        index %= len(self)
        meta = self._meta[index]
        name = meta["name"]
        obs = {} if self.compact else {k: self._episode_obs(index, k) for k in self.obs_keys}
        extra = {
            k: v
            for k, v in meta.items()
            if k not in (*REQUIRED_EPISODE_ATTRS, "name", "has_states")
        }
        return Episode(
            observations=obs,
            actions=self._read(f"{name}/actions").astype(np.float32),
            rewards=self._read(f"{name}/rewards"),
            terminations=self._read(f"{name}/terminations").astype(bool),
            truncations=self._read(f"{name}/truncations").astype(bool),
            seed=int(meta["seed"]),
            success=bool(meta["success"]),
            max_stage=int(meta["max_stage"]),
            states=self._read(f"{name}/states").astype(np.float64) if meta["has_states"] else None,
            index=int(name.split("_")[1]),
            attrs=extra,
        )

    def __iter__(self) -> Iterator[Episode]:
        for i in range(len(self)):
            yield self[i]

    def _episode_obs(self, index: int, key: str) -> np.ndarray:
        if is_image_key(key) or self._lowdim is not None:
            return self._obs(index, key)
        # read this episode alone: the all-episodes cache would fail on another's bad data
        return self._read(f"{self._meta[index]['name']}/obs/{key}")

    def _obs(self, index: int, key: str, sel: Any = ()) -> np.ndarray:
        if is_image_key(key) and self._images is not None:
            return self._images[index][key][sel]
        if not is_image_key(key):
            return self._lowdim_arrays()[index][f"obs/{key}"][sel]
        try:
            return np.asarray(self._dataset(index, key)[sel])
        except OSError as exc:  # h5py raises OSError for unreadable (corrupt) chunks
            name = f"{self._meta[index]['name']}/obs/{key}"
            raise DemoFormatError(
                f"{self.path}: data/{name} cannot be read, the file is corrupt ({exc})"
            ) from exc

    def _lowdim_arrays(self) -> list[dict[str, np.ndarray]]:
        if self._lowdim is None:
            stored = [] if self.compact else self.obs_keys
            keys = [f"obs/{k}" for k in stored if not is_image_key(k)]
            # built aside: an error in one episode must not leave a half list behind that the
            # next call would index
            lowdim = []
            for m in self._meta:
                arrays = {k: self._read(f"{m['name']}/{k}") for k in (*keys, "actions", "rewards")}
                arrays["stage_labels"] = stage_labels(arrays["rewards"])
                lowdim.append(arrays)
            self._lowdim = lowdim
        return self._lowdim

    # ------------------------------------------------------------------ training slices
    def seed(self, seed: int | None) -> None:
        """Reseed the generator :meth:`sample` uses by default."""
        self._rng = np.random.default_rng(seed)

    def sample(
        self,
        batch_size: int,
        horizon: int,
        *,
        rng: np.random.Generator | int | None = None,
        keys: Sequence[str] | None = None,
        as_torch: bool = False,
        device: Any = None,
        channels_first: bool = False,
    ) -> dict[str, Any]:
        """Draw ``batch_size`` slices of ``horizon`` steps, uniformly over all valid slices.

        Returns a dict with one entry per observation key
        (``(B, horizon + 1, ...)``: the observations before and after each step), ``actions``
        ``(B, horizon, A)`` float32, ``rewards`` ``(B, horizon)`` float32, ``stage_labels``
        ``(B, horizon)`` float32 (the maximum stage labels ``s_t = max_{t' >= t} r_{t'}``), and
        ``episodes``/``starts`` ``(B,)`` int64 (where each slice came from). Only the needed
        image frames are read from the file.

        ``keys`` limits the observation keys; ``as_torch=True`` returns tensors (on
        ``device``); ``channels_first=True`` turns images into ``(..., 3, H, W)``.
        """
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        self._check_horizon(horizon)
        generator = self._rng if rng is None else np.random.default_rng(rng)
        try:
            episodes, starts = sample_slices(self.lengths, batch_size, horizon, generator)
        except ValueError as exc:
            raise ValueError(f"{self.path}: {exc}") from None
        return self.slices(
            episodes,
            starts,
            horizon,
            keys=keys,
            as_torch=as_torch,
            device=device,
            channels_first=channels_first,
        )

    def slices(
        self,
        episodes: Sequence[int] | np.ndarray,
        starts: Sequence[int] | np.ndarray,
        horizon: int,
        *,
        keys: Sequence[str] | None = None,
        as_torch: bool = False,
        device: Any = None,
        channels_first: bool = False,
    ) -> dict[str, Any]:
        """The batch of the slices of ``horizon`` steps that start at step ``starts[i]`` of
        episode ``episodes[i]``, in the layout and with the options of :meth:`sample` (which
        is this method on randomly drawn slices); for samplers of one's own.

        Example:
            >>> from stagegym.demos import load
            >>> ds = load("StageGym/ToyPickPlace-v0")
            >>> batch = ds.slices([0, 2], [0, 95], horizon=5, keys=["proprio"])
            >>> batch["proprio"].shape, batch["starts"].tolist()
            ((2, 6, 5), [0, 95])
        """
        self._check_horizon(horizon)
        episodes = np.asarray(episodes, dtype=np.int64).reshape(-1)
        starts = np.asarray(starts, dtype=np.int64).reshape(-1)
        if len(episodes) != len(starts) or len(episodes) == 0:
            raise ValueError(
                f"episodes and starts must be of one non-zero length, got {len(episodes)} and "
                f"{len(starts)}"
            )
        lengths = self.lengths
        bad = (episodes < 0) | (episodes >= len(self))
        if not bad.any():
            bad = (starts < 0) | (starts + horizon > lengths[episodes])
        if bad.any():
            i = int(np.argmax(bad))
            raise IndexError(
                f"{self.path}: no {horizon}-step slice at step {int(starts[i])} of episode "
                f"{int(episodes[i])} ({len(self)} episodes of {lengths.tolist()} steps)"
            )
        if self.compact and keys is None:
            raise DemoFormatError(
                f"{self.path}: a compact file stores no observations; load it with "
                "load(path, render=True) to render them, or pass keys=[] for actions and "
                "rewards only"
            )
        keys = list(self.obs_keys if keys is None else keys)
        unknown = [k for k in keys if k not in self.obs_keys or self.compact]
        if unknown:
            raise KeyError(f"{self.path}: no observation key(s) {unknown}; has {self.obs_keys}")
        lowdim = self._lowdim_arrays()
        out: dict[str, Any] = {}
        for key in keys:
            arr = self._gather(key, episodes, starts, horizon + 1)
            if channels_first and is_image_key(key):
                arr = np.moveaxis(arr, -1, -3)
            out[key] = np.ascontiguousarray(arr)
        steps = [slice(int(s), int(s) + horizon) for s in starts]
        for key in ("actions", "rewards", "stage_labels"):
            out[key] = np.stack(
                [lowdim[e][key][sl] for e, sl in zip(episodes, steps, strict=True)]
            ).astype(np.float32)
        out["episodes"] = episodes
        out["starts"] = starts
        if as_torch:
            torch = require("torch", "torch", "DemoDataset.sample(as_torch=True)")
            out = {k: torch.from_numpy(v).to(device) for k, v in out.items()}
        return out

    def torch_dataset(
        self, horizon: int, *, keys: Sequence[str] | None = None, channels_first: bool = False
    ) -> SliceDataset:
        """A ``torch.utils.data.Dataset`` of every slice of ``horizon`` steps, in file order:
        :class:`stagegym.demos.torch_dataset.SliceDataset` (see there)."""
        from stagegym.demos.torch_dataset import SliceDataset

        return SliceDataset(self, horizon, keys=keys, channels_first=channels_first)

    @staticmethod
    def _check_horizon(horizon: int) -> None:
        if horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon}")

    def _gather(
        self, key: str, episodes: np.ndarray, starts: np.ndarray, length: int
    ) -> np.ndarray:
        """Rows ``start .. start + length`` of ``key`` for every (episode, start) pair."""
        first = self._obs(int(episodes[0]), key, slice(0, 1))
        out = np.empty((len(episodes), length, *first.shape[1:]), dtype=first.dtype)
        lazy_images = is_image_key(key) and self._images is None
        for episode in np.unique(episodes):
            where = np.flatnonzero(episodes == episode)
            if not lazy_images:
                block = self._obs(int(episode), key)
                for i in where:
                    out[i] = block[int(starts[i]) : int(starts[i]) + length]
                continue
            # Read each run of overlapping slices once: h5py's per-call cost exceeds the
            # cost of decompressing a frame, and slices of one episode often overlap.
            order = where[np.argsort(starts[where])]
            run: list[int] = []
            for i in [*order.tolist(), -1]:
                if run and (i < 0 or int(starts[i]) > int(starts[run[-1]]) + length):
                    lo, hi = int(starts[run[0]]), int(starts[run[-1]]) + length
                    block = self._obs(int(episode), key, slice(lo, hi))
                    for j in run:
                        out[j] = block[int(starts[j]) - lo : int(starts[j]) - lo + length]
                    run = []
                if i >= 0:
                    run.append(i)
        return out

    # ------------------------------------------------------------------ validation
    def validate(self, env: Any = None) -> None:
        """Check that this file fits ``env``: id, stage count, observation keys, image sizes,
        dtypes and shapes, action space; raises :class:`DemoMismatchError` naming the file and
        every mismatch. Then (with or without ``env``) check every episode's data against the
        header: shapes and dtypes (already at load), an action space of real numbers (not
        bool), that actions, rewards, states and low-dimensional observations are finite,
        that actions lie inside the action space, rewards are stage rewards (``0..N``) and
        ``max_stage`` agrees with them; raises :class:`DemoFormatError` naming the file, the
        episode and the key. Images are not read."""
        dtype = getattr(self.action_space, "dtype", None)
        if dtype is not None and np.dtype(dtype).kind not in "fiu":
            raise DemoFormatError(
                f"{self.path}: the action space has dtype {dtype}; demo actions are float32, "
                "so the space must be of real numbers (not bool or complex)"
            )
        if env is not None:
            self._validate_env(env)
        for meta in self._meta:
            name = meta["name"]
            stored = [] if self.compact else self.obs_keys
            keys = [f"obs/{k}" for k in stored if not is_image_key(k)]
            keys += ["actions", "rewards", *(["states"] if meta["has_states"] else [])]
            values = {key: self._read(f"{name}/{key}") for key in keys}
            self._check_values(f"{self.path}: data/{name}", meta, values)

    def _check_values(self, where: str, meta: dict[str, Any], values: dict[str, Any]) -> None:
        """Value ranges of one episode: actions inside the action space (with a little float
        slack), stage rewards in ``0..N`` (``0/1`` with ``reward_mode="success"``; any
        finite value with ``"dense"``) and ``max_stage`` at least the highest of them."""
        actions, rewards = values["actions"], values["rewards"]
        space = self.action_space
        if isinstance(space, spaces.Box) and actions.size:
            low, high = space.low.astype(np.float64), space.high.astype(np.float64)
            slack = 1e-5 * np.maximum(1.0, np.maximum(np.abs(low), np.abs(high)))
            outside = (actions < low - slack) | (actions > high + slack)
            if outside.any():
                row, col = np.unravel_index(int(np.argmax(outside)), outside.shape)[:2]
                raise DemoFormatError(
                    f"{where}/actions has {int(outside.sum())} value(s) outside the action "
                    f"space's bounds, first {float(actions[row, col]):g} at row {int(row)} "
                    f"(bounds {float(low.flat[col]):g} .. {float(high.flat[col]):g})"
                )
        mode = self.env_kwargs.get("reward_mode", "stages")
        if mode in ("stages", "success") and rewards.size:
            top = self.num_stages if mode == "stages" else 1
            valid = (rewards >= 0) & (rewards <= top) & (rewards == np.round(rewards))
            if not valid.all():
                row = int(np.argmax(~valid))
                raise DemoFormatError(
                    f"{where}/rewards has {int((~valid).sum())} value(s) that are not stage "
                    f"rewards in 0..{top} (reward_mode {mode!r}), first {float(rewards[row]):g} "
                    f"at row {row}"
                )
            if mode == "stages" and float(rewards.max()) > meta["max_stage"]:
                raise DemoFormatError(
                    f"{where}: max_stage is {meta['max_stage']} but the rewards reach "
                    f"{float(rewards.max()):g}"
                )

    def _validate_env(self, env: Any) -> None:
        base = env.unwrapped
        env_id = env.spec.id if getattr(env, "spec", None) is not None else None
        env_id = env_id or getattr(getattr(base, "task", None), "id", None)
        problems: list[str] = []
        if env_id is not None and env_id != self.env_id:
            problems.append(f"env id: file {self.env_id!r}, env {env_id!r}")
        n = getattr(base, "num_stages", None)
        if n is not None and int(n) != self.num_stages:
            problems.append(f"stage count: file {self.num_stages}, env {n}")
        problems += _compare_spaces("observation", self.observation_space, env.observation_space)
        problems += _compare_spaces("action", self.action_space, env.action_space)
        if problems:
            raise DemoMismatchError(f"{self.path} does not fit the env: " + "; ".join(problems))


def _compare_spaces(what: str, ours: spaces.Space, theirs: spaces.Space) -> list[str]:
    if isinstance(ours, spaces.Dict) and isinstance(theirs, spaces.Dict):
        problems = []
        missing = [k for k in theirs.spaces if k not in ours.spaces]
        extra = [k for k in ours.spaces if k not in theirs.spaces]
        if missing:
            problems.append(f"observation keys {missing} are in the env but not the file")
        if extra:
            problems.append(f"observation keys {extra} are in the file but not the env")
        for key in ours.spaces:
            if key in theirs.spaces:
                problems += _compare_spaces(f"obs/{key}", ours[key], theirs[key])
        return problems
    if type(ours) is not type(theirs):
        return [f"{what} space: file {ours}, env {theirs}"]
    if isinstance(ours, spaces.Box):
        if ours.shape != theirs.shape:
            if is_image_key(what.removeprefix("obs/")) and len(ours.shape) == 3:
                return [
                    f"{what} image size: file {ours.shape[0]}x{ours.shape[1]}, env "
                    f"{theirs.shape[0]}x{theirs.shape[1]} (re-render with "
                    f"`stagegym demos render FILE --image-size {theirs.shape[0]}`)"
                ]
            return [f"{what} shape: file {ours.shape}, env {theirs.shape}"]
        if ours.dtype != theirs.dtype:
            return [f"{what} dtype: file {ours.dtype}, env {theirs.dtype}"]
        if not (np.array_equal(ours.low, theirs.low) and np.array_equal(ours.high, theirs.high)):
            return [f"{what} bounds differ: file {ours}, env {theirs}"]
        return []
    return [] if ours == theirs else [f"{what} space: file {ours}, env {theirs}"]


def _text(value: Any) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def _short(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _plain(value: Any) -> Any:
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.generic):
        return value.item()
    return value
