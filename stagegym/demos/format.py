"""The StageGym demonstration file format: names, version, errors and safe file handling.

A demo file is HDF5 in robomimic's layout with Minari's vocabulary (``datasets/README.md``
writes every group, dataset and attribute down). This module holds what readers and writers
share: the format version, the exception classes (defined in :mod:`stagegym.errors`), JSON
(de)serialisation of Gymnasium spaces, :func:`open_demo_file` (which turns h5py's low-level
failures into errors that name the file and the problem) and :class:`AtomicH5` (write to a
temporary file in the same folder, then ``os.replace`` it over the target, so a reader never
sees a half-written file).

Example:
    >>> from gymnasium import spaces
    >>> import numpy as np
    >>> box = spaces.Box(0, 255, (4, 4, 3), np.uint8)
    >>> space_from_json(space_to_json(spaces.Dict({"rgb_top": box}))) == spaces.Dict(
    ...     {"rgb_top": box})
    True
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from stagegym import atomic
from stagegym.core import is_image_key  # re-exported for existing imports
from stagegym.errors import (  # re-exported for existing imports
    DemoError,
    DemoFormatError,
    DemoMismatchError,
    DemoNotFoundError,
    DemoReplayError,
)

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "IMAGE_COMPRESSION",
    "LIBVER",
    "REQUIRED_EPISODE_ATTRS",
    "REQUIRED_FILE_ATTRS",
    "SEED_MAX",
    "UNKNOWN_SEED",
    "AtomicH5",
    "DemoError",
    "DemoFormatError",
    "DemoMismatchError",
    "DemoNotFoundError",
    "DemoReplayError",
    "check_seed",
    "is_image_key",
    "open_demo_file",
    "space_from_json",
    "space_to_json",
]

#: value of the ``format`` file attribute: tells our files apart from robomimic/Minari/ManiSkill
FORMAT_NAME = "stagegym-demos"
#: bump on any change a reader of the previous version could not read
FORMAT_VERSION = 1
#: HDF5 file-format bounds: 1.10's object headers are ~25 % smaller for files of many short
#: episodes than the 1.8-compatible default, and every HDF5 since 2016 reads them
LIBVER = ("v110", "latest")
#: h5py ``compression``/``compression_opts`` for images: gzip is readable by every HDF5 build
IMAGE_COMPRESSION = ("gzip", 4)

REQUIRED_FILE_ATTRS = (
    "format",
    "format_version",
    "env_id",
    "env_kwargs",
    "num_stages",
    "observation_space",
    "action_space",
    "source",
    "created",
)
REQUIRED_EPISODE_ATTRS = ("seed", "num_samples", "success", "max_stage")
#: the largest storable episode seed: the ``seed`` attribute is an HDF5 int64 (a larger Python
#: int would become an object array, which HDF5 cannot store)
SEED_MAX = 2**63 - 1
#: the ``seed`` attribute of an episode whose seed is unknown
UNKNOWN_SEED = -1


def check_seed(seed: Any, where: str, *, allow_unknown: bool = False) -> int:
    """``seed`` as an int if a demo file can store it, else a ``ValueError`` naming ``where``,
    the seed and the allowed range (``0 .. SEED_MAX``; also ``UNKNOWN_SEED`` when
    ``allow_unknown``).

    Example:
        >>> check_seed(7, "reset")
        7
        >>> check_seed(2**64, "reset")  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        ValueError: reset: seed 18446744073709551616 cannot be stored in a demo file: ...
    """
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise ValueError(
            f"{where}: seed {seed!r} cannot be stored in a demo file: seeds must be integers "
            f"in 0 .. 2**63 - 1 ({SEED_MAX}), not {type(seed).__name__}"
        )
    value = int(seed)
    if allow_unknown and value == UNKNOWN_SEED:
        return value
    if not 0 <= value <= SEED_MAX:
        raise ValueError(
            f"{where}: seed {value} cannot be stored in a demo file: seeds must be integers "
            f"in 0 .. 2**63 - 1 ({SEED_MAX}), the range of the int64 'seed' attribute"
        )
    return value


# ----------------------------------------------------------------------------- spaces as JSON
def _bound(values: np.ndarray) -> Any:
    # Uniform bounds (the common case) are stored as one number; JSON has no inf, so
    # infinities are spelled as strings.
    flat = np.asarray(values, dtype=np.float64).ravel()
    if flat.size and np.all(flat == flat[0]):
        flat = flat[:1]
    out = [v if np.isfinite(v) else ("inf" if v > 0 else "-inf") for v in flat.tolist()]
    return out[0] if len(out) == 1 else out


def _unbound(value: Any, shape: tuple[int, ...]) -> np.ndarray:
    values = np.asarray(value if isinstance(value, list) else [value], dtype=object)
    arr = np.array([float(v) for v in values.ravel()], dtype=np.float64)
    return np.broadcast_to(arr, shape).copy() if arr.size == 1 else arr.reshape(shape)


def space_to_json(space: spaces.Space) -> str:
    """Serialise a ``Box``/``Discrete``/``Dict`` space to a JSON string."""
    return json.dumps(_space_to_dict(space), sort_keys=False)


def _space_to_dict(space: spaces.Space) -> dict[str, Any]:
    if isinstance(space, spaces.Dict):
        return {"type": "Dict", "spaces": {k: _space_to_dict(s) for k, s in space.items()}}
    if isinstance(space, spaces.Box):
        return {
            "type": "Box",
            "shape": list(space.shape),
            "dtype": np.dtype(space.dtype).name,
            "low": _bound(space.low),
            "high": _bound(space.high),
        }
    if isinstance(space, spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n), "start": int(space.start)}
    raise TypeError(f"demo files support Box, Discrete and Dict spaces, not {space!r}")


def space_from_json(text: str | Mapping[str, Any]) -> spaces.Space:
    """Inverse of :func:`space_to_json`."""
    data = json.loads(text) if isinstance(text, str) else text
    kind = data["type"]
    if kind == "Dict":
        return spaces.Dict({k: space_from_json(v) for k, v in data["spaces"].items()})
    if kind == "Box":
        shape = tuple(data["shape"])
        dtype = np.dtype(data["dtype"])
        # cast the bounds to the space's dtype first: Box warns about float64 bounds
        low = _unbound(data["low"], shape).astype(dtype)
        high = _unbound(data["high"], shape).astype(dtype)
        return spaces.Box(low, high, shape, dtype)
    if kind == "Discrete":
        return spaces.Discrete(data["n"], start=data.get("start", 0))
    raise ValueError(f"unknown space type {kind!r}")


# ----------------------------------------------------------------------------- reading
def open_demo_file(path: str | os.PathLike[str]) -> Any:
    """Open a demo file read-only and check it is one of ours; returns the ``h5py.File``.

    Raises :class:`DemoNotFoundError` for a missing file and :class:`DemoFormatError` for
    anything else that makes it unreadable, each naming the file and the problem.
    """
    import h5py

    if not str(path).strip():
        # Path("") is "." (the working directory): say what was actually passed
        raise DemoNotFoundError(f"{str(path)!r}: empty path, expected a demo file (.hdf5)")
    path = Path(path)
    if not path.exists():
        raise DemoNotFoundError(f"{path}: no such demo file")
    if path.is_dir():
        raise DemoFormatError(f"{path}: is a directory, not a demo file")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise DemoFormatError(f"{path}: {_describe_open_error(path, exc)}") from exc
    try:
        _check_header(path, f)
    except BaseException:
        f.close()
        raise
    return f


def _describe_open_error(path: Path, exc: OSError) -> str:
    text = str(exc)
    with open(path, "rb") as fh:
        head = fh.read(8)
    if path.stat().st_size == 0:
        return "the file is empty (an interrupted write?)"
    if "truncated" in text:
        return f"truncated HDF5 file, it ends early (an interrupted copy?) ({text})"
    if head != b"\x89HDF\r\n\x1a\n":
        return f"not an HDF5 file (first bytes {head!r})"
    return f"corrupt HDF5 file ({text})"


def _check_header(path: Path, f: Any) -> None:
    attrs = f.attrs
    if attrs.get("format") != FORMAT_NAME:
        hint = ""
        if any(k.startswith("traj_") for k in f):
            hint = " It looks like a ManiSkill trajectory: use `stagegym demos import-maniskill`."
        elif "data" in f and "format" not in attrs:
            hint = " It looks like a robomimic file."
        elif any(k.startswith("episode_") for k in f):
            hint = " It looks like a Minari dataset file."
        raise DemoFormatError(
            f"{path}: not a StageGym demo file (attribute 'format' is "
            f"{attrs.get('format')!r}, expected {FORMAT_NAME!r}).{hint}"
        )
    raw = attrs.get("format_version", -1)
    if isinstance(raw, bool | np.bool_) or not isinstance(raw, int | np.integer):
        raise DemoFormatError(
            f"{path}: invalid format_version {_plain_attr(raw)!r}, expected an integer (this "
            f"StageGym reads versions 1 to {FORMAT_VERSION})"
        )
    version = int(raw)
    if version > FORMAT_VERSION:
        raise DemoFormatError(
            f"{path}: format_version {version} is newer than this StageGym reads "
            f"({FORMAT_VERSION}); upgrade stagegym"
        )
    if version < 1:
        raise DemoFormatError(f"{path}: invalid format_version {version}")
    missing = [k for k in REQUIRED_FILE_ATTRS if k not in attrs]
    if missing:
        raise DemoFormatError(f"{path}: missing file attribute(s) {missing}")
    if "data" not in f:
        raise DemoFormatError(f"{path}: missing group 'data'")


def _plain_attr(value: Any) -> Any:
    if isinstance(value, bytes):
        return value.decode(errors="replace")
    if isinstance(value, np.generic):
        return value.item()
    return value


# ----------------------------------------------------------------------------- writing
class AtomicH5:
    """An ``h5py.File`` that is written to a temporary file beside ``path`` and only replaces
    ``path`` on :meth:`commit`.

    With ``keep_existing=True`` the existing file is copied first (copy-on-write), so appending
    never touches the original until the new version is complete. :meth:`abort` (or an
    exception inside a ``with`` block) deletes the temporary file and leaves ``path`` as it was.

    Example:
        >>> import os, tempfile
        >>> target = os.path.join(tempfile.mkdtemp(), "x.hdf5")
        >>> with AtomicH5(target) as f:
        ...     _ = f.create_dataset("a", data=[1, 2])
        >>> os.path.exists(target), [p for p in os.listdir(os.path.dirname(target))]
        (True, ['x.hdf5'])
    """

    def __init__(self, path: str | os.PathLike[str], *, keep_existing: bool = False) -> None:
        import h5py

        self.path = Path(path)
        # The writer's pid in the name tells a later writer whether a leftover temporary file
        # belongs to a live process (leave it) or to one that was killed (recover or remove it).
        self.tmp_path = atomic.temp_path(self.path)
        if keep_existing and self.path.exists():
            shutil.copyfile(self.path, self.tmp_path)
            self.file = h5py.File(self.tmp_path, "a", libver=LIBVER)
        else:
            self.file = h5py.File(self.tmp_path, "w", libver=LIBVER)
        self.closed = False

    def commit(self) -> Path:
        """Close the temporary file and move it over ``path`` (atomic on POSIX)."""
        if self.closed:
            raise RuntimeError(f"{self.path}: already committed or aborted")
        self.file.close()
        atomic.replace(self.tmp_path, self.path)
        self.closed = True
        return self.path

    def abort(self) -> None:
        """Discard everything written since construction."""
        if self.closed:
            return
        try:
            self.file.close()
        finally:
            self.tmp_path.unlink(missing_ok=True)
            self.closed = True

    def __enter__(self) -> Any:
        return self.file

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.abort()
