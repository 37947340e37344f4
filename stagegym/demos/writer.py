"""Writing demo files: :class:`DemoWriter` adds episodes to a new or an existing file atomically.

Every writer of the format (the recorder, replay rendering, the ManiSkill importer, demo
generation) goes through this class, so the layout is defined in one place.
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Mapping
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from stagegym import atomic
from stagegym.atomic import ensure_free_space
from stagegym.core import is_image_key
from stagegym.demos.dataset import DemoDataset
from stagegym.demos.episode import Episode
from stagegym.demos.format import (
    FORMAT_NAME,
    FORMAT_VERSION,
    IMAGE_COMPRESSION,
    AtomicH5,
    check_seed,
    open_demo_file,
    space_to_json,
)
from stagegym.errors import DemoError, DemoFormatError, DemoMismatchError
from stagegym.runlock import file_lock

__all__ = ["DemoWriter", "env_kwargs_to_json", "recover_partials"]

# An episode is written under this prefix and renamed to demo_<i> only when complete, so a
# failure part-way leaves no half episode that readers would take for a broken file.
_INCOMPLETE_PREFIX = "incomplete_"

# Root attribute of a temporary file (removed at commit): what the target was when the file
# was started, so that a leftover one can be recovered without losing newer episodes.
_PARTIAL_ATTR = "stagegym_partial_of"

# Arrays smaller than this are stored contiguous and uncompressed: a chunked, compressed
# dataset costs a few kB of B-tree and filter metadata, more than a short episode's rewards.
_COMPRESS_MIN_BYTES = 4 * 1024


def env_kwargs_to_json(kwargs: Mapping[str, Any]) -> str:
    """JSON of ``gym.make`` keyword arguments (tuples become lists), sorted by key."""

    def default(value: Any) -> Any:
        if isinstance(value, tuple | set | frozenset):
            return list(value)
        if isinstance(value, np.generic):
            return value.item()
        raise TypeError(f"env kwarg value {value!r} cannot be stored as JSON")

    return json.dumps(dict(kwargs), sort_keys=True, default=default)


def _check_action_space(path: Path, space: spaces.Space) -> None:
    """Refuse an action space whose actions a demo file cannot store: actions are float32, so
    a ``Box`` of bools (or any dtype but a real number's) would come back as something else."""
    if isinstance(space, spaces.Box) and np.dtype(space.dtype).kind not in "fiu":
        raise ValueError(
            f"{path}: the action space has dtype {np.dtype(space.dtype)}; demo files store "
            "actions as float32, so they must be real numbers (not bool or complex)"
        )


class DemoWriter:
    """Adds episodes to the demo file at ``path``; nothing reaches ``path`` before
    :meth:`commit`.

    ``mode="w"`` starts a new file (replacing any old one at commit), ``mode="a"`` keeps the
    episodes of an existing file (it must be for the same env id, env kwargs and spaces) and
    appends after them. ``store_observations=False`` writes a *compact* file: no ``obs``
    groups, only actions, rewards, flags and ``states``, from which replay re-renders
    observations. The work happens in a temporary copy beside ``path`` (see
    :class:`~stagegym.demos.format.AtomicH5`), so an interrupted run leaves the old file intact.

    Example:
        >>> import os, tempfile, numpy as np
        >>> from gymnasium import spaces
        >>> obs_space = spaces.Dict({"proprio": spaces.Box(-1, 1, (2,), np.float32)})
        >>> path = os.path.join(tempfile.mkdtemp(), "d.hdf5")
        >>> w = DemoWriter(path, env_id="StageGym/ToyPickPlace-v0", env_kwargs={},
        ...                num_stages=2, observation_space=obs_space,
        ...                action_space=spaces.Box(-1, 1, (3,), np.float32), source="doc")
        >>> w.add_episode(Episode({"proprio": np.zeros((2, 2), np.float32)},
        ...     np.zeros((1, 3), np.float32), np.zeros(1), np.zeros(1, bool), np.ones(1, bool),
        ...     seed=0, success=False, max_stage=0))
        0
        >>> w.commit().name, w.num_episodes
        ('d.hdf5', 1)
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        env_id: str,
        env_kwargs: Mapping[str, Any],
        num_stages: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        source: str,
        mode: str = "a",
        stage_names: tuple[str, ...] | None = None,
        extra_attrs: Mapping[str, Any] | None = None,
        store_observations: bool = True,
        lock: bool = True,
    ) -> None:
        if mode not in ("a", "w"):
            raise ValueError(f"mode must be 'a' (append) or 'w' (overwrite), got {mode!r}")
        self.path = atomic.check_output_file(path)
        _check_action_space(self.path, action_space)
        header = {
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "env_id": env_id,
            "env_kwargs": env_kwargs_to_json(env_kwargs),
            "num_stages": int(num_stages),
            "observation_space": space_to_json(observation_space),
            "action_space": space_to_json(action_space),
            "source": source,
            "compact": not store_observations,
        }
        self._obs_space = observation_space
        self._num_stages = int(num_stages)
        self.store_observations = bool(store_observations)
        # a second writer of the same file is refused, naming the first (``lock=False``: the
        # caller holds :func:`~stagegym.runlock.file_lock` itself, as RecordDemos does)
        self._lock = file_lock(self.path).acquire() if lock else None
        try:
            self._open(header, mode, stage_names, extra_attrs)
        except BaseException:
            self._release()
            raise

    def _release(self) -> None:
        if self._lock is not None:
            self._lock.release()
            self._lock = None

    def _open(
        self,
        header: dict[str, Any],
        mode: str,
        stage_names: tuple[str, ...] | None,
        extra_attrs: Mapping[str, Any] | None,
    ) -> None:
        recover_partials(self.path)
        target = _identity(self.path)
        appending = mode == "a" and target is not None
        if appending:
            self._check_compatible(header)
        self._h5 = AtomicH5(self.path, keep_existing=appending)
        f = self._h5.file
        if not appending:
            f.attrs.update(header)
            f.attrs["created"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
            if stage_names is not None:
                f.attrs["stage_names"] = json.dumps(list(stage_names))
            from stagegym import __version__

            f.attrs["stagegym_version"] = __version__
            f.create_group("data")
        for key, value in (extra_attrs or {}).items():
            f.attrs[key] = value
        self._data = f["data"]
        self._next = 1 + max((int(k.split("_")[1]) for k in self._data), default=-1)
        f.attrs[_PARTIAL_ATTR] = json.dumps({"target": target, "episodes": len(self._data)})
        f.flush()

    @classmethod
    def for_env(
        cls,
        path: str | os.PathLike[str],
        env: Any,
        *,
        env_id: str,
        env_kwargs: Mapping[str, Any],
        source: str,
        mode: str = "a",
        extra_attrs: Mapping[str, Any] | None = None,
        store_observations: bool = True,
        lock: bool = True,
    ) -> DemoWriter:
        """A writer whose header (stage count and names, spaces) is read off ``env``."""
        base = env.unwrapped
        return cls(
            path,
            env_id=env_id,
            env_kwargs=env_kwargs,
            num_stages=int(getattr(base, "num_stages", 1)),
            observation_space=env.observation_space,
            action_space=env.action_space,
            source=source,
            mode=mode,
            stage_names=getattr(base, "stage_names", None),
            extra_attrs=extra_attrs,
            store_observations=store_observations,
            lock=lock,
        )

    def _check_compatible(self, header: Mapping[str, Any]) -> None:
        with open_demo_file(self.path) as f:
            keys = (
                "env_id",
                "env_kwargs",
                "num_stages",
                "observation_space",
                "action_space",
                "compact",
            )
            for key in keys:
                old, new = f.attrs.get(key, False), header[key]
                if isinstance(old, bytes):
                    old = old.decode()
                if old != new:
                    raise DemoMismatchError(
                        f"{self.path}: cannot append: the file's {key} is {old!r}, the new "
                        f"episodes' is {new!r} (write to another file or use mode='w')"
                    )

    @property
    def num_episodes(self) -> int:
        """Episodes in the file so far (earlier ones included when appending)."""
        if self._h5.closed:
            with open_demo_file(self.path) as f:
                return len(f["data"])
        return len(self._data)

    def add_episode(self, episode: Episode) -> int:
        """Write ``episode`` as ``data/demo_<i>``; returns ``i``.

        All or nothing: a failure part-way (an unstorable attribute, a full disk) removes what
        was written of this episode and re-raises, so the earlier episodes and the file stay
        valid and the writer can go on. A seed outside ``0 .. 2**63 - 1`` (or -1, unknown), a
        ``max_stage`` outside ``0..N`` or a ``success`` that disagrees with it (success is
        reaching stage N) is refused before anything is written.
        """
        index = self._next
        name = f"demo_{index}"
        where = f"{self.path}: data/{name}"
        seed = check_seed(episode.seed, where, allow_unknown=True)
        episode.check(where)
        stage, n = int(episode.max_stage), self._num_stages
        if not 0 <= stage <= n:
            raise ValueError(f"{where}: max_stage {stage} is not in 0 .. {n} (num_stages)")
        if bool(episode.success) != (stage == n):
            raise ValueError(
                f"{where}: success is {bool(episode.success)} but max_stage is {stage} of {n} "
                "(success is reaching the last stage); readers would refuse the file"
            )
        if self.store_observations:
            missing = [k for k in self._obs_space.spaces if k not in episode.observations]
            if missing:
                raise ValueError(f"{where}: observations lack keys {missing}")
        elif episode.states is None:
            raise ValueError(f"{where}: a compact file (no observations) needs states to replay")
        ensure_free_space(self.path, episode_nbytes(episode), f"episode data/{name}")
        staging = _INCOMPLETE_PREFIX + name
        if staging in self._data:  # left by a failure whose clean-up failed too
            del self._data[staging]
        group = self._data.create_group(staging)
        try:
            self._write_episode(group, episode, seed)
            self._data.move(staging, name)
        except BaseException:
            # Roll back this episode only. HDF5 does not reclaim the space of deleted objects,
            # so a failed episode costs some file size until the file is rewritten.
            if staging in self._data:
                del self._data[staging]
            raise
        self._data.attrs["total"] = int(self._data.attrs.get("total", 0)) + episode.num_samples
        self._next += 1
        # Flush so that the temporary file holds every finished episode in a consistent state
        # if the process is killed: the next writer of the file can then recover them.
        self._h5.file.flush()
        return index

    def _write_episode(self, group: Any, episode: Episode, seed: int) -> None:
        group.attrs["seed"] = seed
        group.attrs["num_samples"] = episode.num_samples
        group.attrs["success"] = bool(episode.success)
        group.attrs["max_stage"] = int(episode.max_stage)
        for key, value in episode.attrs.items():
            group.attrs[key] = value
        if self.store_observations:
            obs = group.create_group("obs")
            for key, value in episode.observations.items():
                _write(obs, key, np.asarray(value), image=is_image_key(key))
        _write(group, "actions", np.asarray(episode.actions, np.float32))
        _write(group, "rewards", np.asarray(episode.rewards, np.float32))
        _write(group, "terminations", np.asarray(episode.terminations, bool))
        _write(group, "truncations", np.asarray(episode.truncations, bool))
        if episode.states is not None:
            states = np.asarray(episode.states, np.float64)
            # Simulators with float32 state (SAPIEN) lose nothing in float32: half the bytes
            narrow = states.astype(np.float32)
            _write(group, "states", narrow if np.array_equal(narrow, states) else states)

    def commit(self) -> Path:
        """Finish the file and move it into place; the writer cannot be used afterwards."""
        for name in [k for k in self._data if k.startswith(_INCOMPLETE_PREFIX)]:
            del self._data[name]  # only left when a failed episode's clean-up failed too
        del self._h5.file.attrs[_PARTIAL_ATTR]
        self._h5.file.flush()
        try:
            return self._h5.commit()
        finally:
            self._release()

    def abort(self) -> None:
        """Discard this writer's episodes; the file at ``path`` stays as it was."""
        try:
            self._h5.abort()
        finally:
            self._release()

    @property
    def closed(self) -> bool:
        return self._h5.closed

    def __enter__(self) -> DemoWriter:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.abort()


def recover_partials(path: str | os.PathLike[str]) -> list[str]:
    """Deal with the temporary files that killed writers of ``path`` left behind; returns
    what was done, one line per file, each also issued as a ``RuntimeWarning``.

    A writer works on ``.<name>.<pid>.<random>.partial`` beside ``path`` (see
    :class:`~stagegym.demos.format.AtomicH5`) and flushes it after every finished episode. A
    leftover one whose process is gone is: recovered (moved over ``path``) when it opens, its
    episodes read, it holds finished episodes that ``path`` lacks and ``path`` is unchanged
    since the writer started; kept as ``<stem>.recovered<suffix>`` beside ``path`` when
    ``path`` changed since (another writer committed: merging could lose its episodes);
    otherwise removed (unreadable, or nothing that ``path`` lacks). An episode the process
    was writing when it died is dropped. :class:`DemoWriter` calls this on open, so a new
    recording of ``path`` picks the episodes up.

    Example:
        >>> import os, tempfile
        >>> folder = tempfile.mkdtemp()
        >>> dead = os.path.join(folder, ".d.hdf5.999999999.x.partial")  # no such process
        >>> open(dead, "wb").close()
        >>> import warnings
        >>> with warnings.catch_warnings():
        ...     warnings.simplefilter("ignore")
        ...     [line.split(": ")[1] for line in recover_partials(os.path.join(folder, "d.hdf5"))]
        ['removed .d.hdf5.999999999.x.partial']
        >>> os.listdir(folder)
        []
    """
    path = Path(path)
    done = []
    for tmp in atomic.stale_temp_files(path):
        what = "the temporary file of an interrupted write"
        try:
            line = _recover(tmp, path, what)
        except (DemoError, OSError, KeyError, ValueError, TypeError) as exc:
            tmp.unlink(missing_ok=True)
            line = f"{path}: removed {tmp.name}: {what} could not be opened or read ({exc})"
        warnings.warn(line, RuntimeWarning, stacklevel=2)
        done.append(line)
    return done


def _identity(path: Path) -> list[int] | None:
    """What tells one version of ``path`` from the next (each commit makes a new inode)."""
    try:
        st = path.stat()
    except FileNotFoundError:
        return None
    return [st.st_ino, st.st_size, st.st_mtime_ns]


def _recover(tmp: Path, path: Path, what: str) -> str:
    import h5py

    if tmp.stat().st_size == 0:
        raise DemoFormatError("it is empty")
    _clear_write_flag(tmp)
    with h5py.File(tmp, "r+") as f:
        if _PARTIAL_ATTR not in f.attrs:
            raise DemoFormatError(f"no {_PARTIAL_ATTR!r} attribute: not a demo writer's file")
        base = json.loads(f.attrs[_PARTIAL_ATTR])
        data = f["data"]
        for name in [k for k in data if k.startswith(_INCOMPLETE_PREFIX)]:
            del data[name]  # the episode being written when the process died
        new = len(data) - int(base["episodes"])
        del f.attrs[_PARTIAL_ATTR]
    if new <= 0:
        tmp.unlink()
        return f"{path}: removed {tmp.name}: {what} held no episodes that the file lacks"
    with DemoDataset(tmp) as ds:  # a DemoFormatError here removes the file
        for index in range(len(ds) - new, len(ds)):
            ds[index]
    if base["target"] != _identity(path):
        keep = path.with_name(f"{path.stem}.recovered{path.suffix}")
        count = 1
        while keep.exists():
            count += 1
            keep = path.with_name(f"{path.stem}.recovered-{count}{path.suffix}")
        atomic.replace(tmp, keep)
        return (
            f"{path}: kept {tmp.name}, {what} with {new} finished episode(s) that the file "
            f"lacks, as {keep.name}: the file changed since that write began, so the two "
            "cannot be merged safely"
        )
    atomic.replace(tmp, path)
    return f"{path}: recovered {new} episode(s) from {tmp.name}, {what}"


def _clear_write_flag(path: Path) -> None:
    """Clear the "open for writing" flag that a killed writer leaves in the superblock (what
    ``h5clear -s`` does): HDF5 refuses to open such a file at all.

    Only superblock versions 2 and 3 (``libver`` 1.10 and later, what :data:`LIBVER` writes)
    have the flag; they end in a Jenkins lookup3 checksum, recomputed here. The stored checksum
    is verified first, so a file this does not understand is left as it is.
    """
    with open(path, "r+b") as fh:
        head = fh.read(12)
        if head[:8] != b"\x89HDF\r\n\x1a\n" or head[8] not in (2, 3) or head[11] == 0:
            return
        size = 12 + 4 * head[9]  # flags, then 4 addresses of `size of offsets` bytes
        fh.seek(0)
        block = bytearray(fh.read(size + 4))
        if len(block) < size + 4:
            return
        stored = int.from_bytes(block[size:], "little")
        if _lookup3(bytes(block[:size])) != stored:
            return
        block[11] = 0
        block[size:] = _lookup3(bytes(block[:size])).to_bytes(4, "little")
        fh.seek(0)
        fh.write(block)


def _lookup3(data: bytes, initval: int = 0) -> int:
    """Bob Jenkins' lookup3 ``hashlittle``, HDF5's metadata checksum.

    Example (test vectors from lookup3.c):
        >>> hex(_lookup3(b"")), hex(_lookup3(b"Four score and seven years ago"))
        ('0xdeadbeef', '0x17770551')
        >>> hex(_lookup3(b"Four score and seven years ago", 1))
        '0xcd628161'
    """
    mask = 0xFFFFFFFF

    def rot(x: int, k: int) -> int:
        return ((x << k) | (x >> (32 - k))) & mask

    def add_words(a: int, b: int, c: int, chunk: bytes) -> tuple[int, int, int]:
        words = [int.from_bytes(chunk[i : i + 4], "little") for i in (0, 4, 8)]
        return (a + words[0]) & mask, (b + words[1]) & mask, (c + words[2]) & mask

    a = b = c = (0xDEADBEEF + len(data) + initval) & mask
    rest = len(data)
    pos = 0
    while rest > 12:
        a, b, c = add_words(a, b, c, data[pos : pos + 12])
        # lookup3's mix(): one step six times, each on (a, b, c) rotated one place further
        for k in (4, 6, 8, 16, 19, 4):
            a = (a - c) & mask
            a ^= rot(c, k)
            c = (c + b) & mask
            a, b, c = b, c, a
        rest -= 12
        pos += 12
    if rest == 0:
        return c
    a, b, c = add_words(a, b, c, data[pos:] + bytes(12 - rest))  # missing bytes add nothing
    # lookup3's final(): one step seven times, each on (a, b, c) rotated one place further
    for k in (14, 11, 25, 16, 4, 14, 24):
        c ^= b
        c = (c - rot(b, k)) & mask
        a, b, c = b, c, a
    return b  # after seven rotations, lookup3's c is in b


def episode_nbytes(episode: Episode) -> int:
    """The uncompressed size of ``episode``'s arrays (actions, rewards, observations,
    states): an upper bound on what it adds to a demo file."""
    arrays = [episode.actions, episode.rewards, *(episode.observations or {}).values()]
    if episode.states is not None:
        arrays.append(episode.states)
    return sum(np.asarray(a).nbytes for a in arrays)


def _write(group: Any, name: str, data: np.ndarray, *, image: bool = False) -> None:
    if image:
        if data.dtype != np.uint8 or data.ndim != 4 or data.shape[-1] != 3:
            raise ValueError(
                f"image {name!r} must be uint8 (T+1, H, W, 3), got {data.dtype} {data.shape}"
            )
        comp, level = IMAGE_COMPRESSION
        group.create_dataset(
            name,
            data=data,
            chunks=(1, *data.shape[1:]),
            compression=comp,
            compression_opts=level,
        )
    elif data.nbytes >= _COMPRESS_MIN_BYTES:
        group.create_dataset(name, data=data, compression="gzip", compression_opts=4, shuffle=True)
    else:
        group.create_dataset(name, data=data)
