"""The StageGym demonstration file format: names, version, errors and safe file handling.

A demo file is HDF5 in robomimic's layout with Minari's vocabulary (``stagegym/datasets/README.md``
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
from stagegym.atomic import ensure_free_space
from stagegym.errors import (
    DemoFormatError,
    DemoNotFoundError,
)

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "IMAGE_COMPRESSION",
    "LIBVER",
    "MAX_EPISODE_STEPS",
    "MAX_HEADER_JSON_BYTES",
    "MAX_JSON_DEPTH",
    "MAX_LOWDIM_BYTES",
    "MAX_SPACE_ELEMENTS",
    "MAX_STAGES",
    "REQUIRED_EPISODE_ATTRS",
    "REQUIRED_FILE_ATTRS",
    "SEED_MAX",
    "UNKNOWN_SEED",
    "AtomicH5",
    "check_env_id",
    "check_seed",
    "check_self_contained",
    "load_header_json",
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

# Bounds on what a file's header may ask a reader to allocate, checked before anything is
# built from it: a file is data from anywhere, and a few header bytes must not be able to
# claim gigabytes of memory or a Python stack deeper than the interpreter's.
#: the largest JSON attribute (``env_kwargs``, the spaces, ``stage_names``)
MAX_HEADER_JSON_BYTES = 8 << 20
#: the deepest nesting of lists and objects in a JSON attribute
MAX_JSON_DEPTH = 32
#: the most elements of one space (all of a ``Dict``'s boxes together): 2048x2048 RGB fits
MAX_SPACE_ELEMENTS = 1 << 24
#: the most stages a task may have (``num_stages``)
MAX_STAGES = 1000
#: the most steps of one episode (``num_samples``)
MAX_EPISODE_STEPS = 10_000_000
#: the largest low-dimensional dataset (actions, rewards, states, proprio ...) of one
#: episode, which readers load whole; images are read per frame
MAX_LOWDIM_BYTES = 1 << 30
#: the dtypes a Box of a demo file may have
_BOX_DTYPES = frozenset(
    ["bool", "int8", "int16", "int32", "int64", "uint8", "uint16", "uint32", "uint64",
     "float16", "float32", "float64"]
)  # fmt: skip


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


def check_env_id(path: Any, env_id: str) -> str:
    """``env_id`` of the file ``path`` if it is a registered StageGym task id, else a
    :class:`DemoFormatError`. A file must not choose code to run: Gymnasium's
    ``"module:Env-v0"`` form imports ``module`` (any ``.py`` file beside the user's working
    directory) before making the env, so it is refused (``"stagegym:"`` alone is allowed,
    as ``stagegym`` is imported anyway).

    Example:
        >>> check_env_id("f.hdf5", "sg_helpers:StageGym/ToyPickPlace-v0")  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        stagegym.errors.DemoFormatError: f.hdf5: env_id 'sg_helpers:StageGym/ToyPickPlace-v0' ...
    """
    from stagegym.specs import TASKS

    bare = env_id.removeprefix("stagegym:")
    if bare in TASKS:
        return bare
    if ":" in bare:
        why = (
            "names a module to import (Gymnasium's 'module:id' form), which would run that "
            "module's code; a demo file may only name a registered StageGym task"
        )
    else:
        why = "is not a registered StageGym task id"
    raise DemoFormatError(f"{path}: env_id {_short(env_id)} {why} (e.g. 'StageGym/PickPlace-v0')")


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
    """Inverse of :func:`space_to_json`.

    The JSON is checked before anything is allocated from it (a ``ValueError`` says what is
    wrong): at most :data:`MAX_HEADER_JSON_BYTES` of text nested at most
    :data:`MAX_JSON_DEPTH` deep, shapes of non-negative integers, at most
    :data:`MAX_SPACE_ELEMENTS` elements in all and a numeric dtype.

    Example:
        >>> space_from_json('{"type": "Box", "shape": [3000000000], "dtype": "float32", '
        ...                 '"low": -1, "high": 1}')  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        ValueError: Box shape [3000000000] has 3000000000 elements, more than ...
    """
    data = load_header_json(text, "") if isinstance(text, str) else text
    budget = [MAX_SPACE_ELEMENTS]
    return _space_from_dict(data, budget)


def _space_from_dict(data: Any, budget: list[int]) -> spaces.Space:
    if not isinstance(data, Mapping) or "type" not in data:
        raise ValueError(f"a space must be a JSON object with a 'type', not {_short(data)}")
    kind = data["type"]
    if kind == "Dict":
        subspaces = data.get("spaces")
        if not isinstance(subspaces, Mapping):
            raise ValueError(f"a Dict space needs an object 'spaces', not {_short(subspaces)}")
        return spaces.Dict({str(k): _space_from_dict(v, budget) for k, v in subspaces.items()})
    if kind == "Box":
        shape = _checked_shape(data.get("shape"), budget)
        name = data.get("dtype")
        if not isinstance(name, str) or name not in _BOX_DTYPES:
            raise ValueError(f"Box dtype {_short(name)} is not one of {sorted(_BOX_DTYPES)}")
        dtype = np.dtype(name)
        # cast the bounds to the space's dtype first: Box warns about float64 bounds
        low = _unbound(data["low"], shape).astype(dtype)
        high = _unbound(data["high"], shape).astype(dtype)
        return spaces.Box(low, high, shape, dtype)
    if kind == "Discrete":
        n, start = data.get("n"), data.get("start", 0)
        for key, value, low in (("n", n, 1), ("start", start, -(2**62))):
            if isinstance(value, bool) or not isinstance(value, int) or not low <= value < 2**62:
                raise ValueError(f"Discrete {key} must be an integer, not {_short(value)}")
        return spaces.Discrete(n, start=start)
    raise ValueError(f"unknown space type {_short(kind)}")


def _checked_shape(shape: Any, budget: list[int]) -> tuple[int, ...]:
    ok = isinstance(shape, list) and len(shape) <= 16
    ok = ok and all(isinstance(d, int) and not isinstance(d, bool) and d >= 0 for d in shape)
    if not ok:
        raise ValueError(
            f"Box shape must be a list of at most 16 non-negative integers, not {_short(shape)}"
        )
    size = 1
    for dim in shape:  # Python ints: no overflow
        size *= dim
    if size > budget[0]:
        raise ValueError(
            f"Box shape {shape} has {size} elements, more than a demo file's spaces may hold "
            f"({MAX_SPACE_ELEMENTS} in all)"
        )
    budget[0] -= size
    return tuple(shape)


def load_header_json(text: Any, what: str) -> Any:
    """``json.loads`` of a header attribute, refused with a ``ValueError`` naming ``what``
    (if given) when it is longer than :data:`MAX_HEADER_JSON_BYTES` or nested deeper than
    :data:`MAX_JSON_DEPTH` (so a few bytes of header cannot exhaust memory or the stack).

    Example:
        >>> load_header_json("[" * 100_000 + "]" * 100_000, "env_kwargs")
        Traceback (most recent call last):
        ...
        ValueError: env_kwargs: JSON nested deeper than 32 levels
    """
    if isinstance(text, bytes):
        text = text.decode(errors="replace")
    prefix = f"{what}: " if what else ""
    if not isinstance(text, str):
        raise ValueError(f"{prefix}expected a JSON string, not {type(text).__name__}")
    if len(text) > MAX_HEADER_JSON_BYTES:
        raise ValueError(
            f"{prefix}{len(text)} characters of JSON, more than the {MAX_HEADER_JSON_BYTES} a "
            "demo file's header may hold"
        )
    too_deep = ValueError(f"{prefix}JSON nested deeper than {MAX_JSON_DEPTH} levels")
    try:
        data = json.loads(text)
    except RecursionError:
        raise too_deep from None
    except ValueError as exc:
        raise ValueError(f"{prefix}not valid JSON ({exc})") from None
    stack = [(data, 1)]
    while stack:  # iterative: the depth is what is being checked
        value, depth = stack.pop()
        if isinstance(value, dict | list):
            if depth > MAX_JSON_DEPTH:
                raise too_deep
            children = value.values() if isinstance(value, dict) else value
            stack.extend((child, depth + 1) for child in children)
    return data


def _short(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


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
        check_self_contained(path, f)
    except BaseException:
        f.close()
        raise
    return f


def check_self_contained(path: Any, f: Any) -> None:
    """Refuse an HDF5 file whose data lives outside it: an external link, a soft link that
    is not a path inside the file, a dataset stored in external raw files
    (``create_dataset(..., external=...)``) or a virtual dataset (VDS) mapping other files.
    Each would let a file handed over by someone else make a reader open any file on this
    machine (``/etc/passwd``, an SSH key) and return it as data. StageGym's writers never
    make any of them. Raises :class:`DemoFormatError` naming ``path`` and the object.

    Only HDF5 metadata is read (every link once, every dataset's creation properties).
    """
    import h5py

    problems: list[str] = []

    def visit(name: bytes, info: Any) -> None:
        where = "/" + name.decode(errors="replace")
        if info.type == h5py.h5l.TYPE_EXTERNAL:
            target = f.id.links.get_val(name)
            file_name, obj = (t.decode(errors="replace") for t in target)
            problems.append(f"{where} is an external link to {obj} in {file_name}")
        elif info.type == h5py.h5l.TYPE_SOFT:
            # a soft link names a path in this file; it can only leave the file through an
            # external link, which this walk finds where it is
            return
        elif info.type != h5py.h5l.TYPE_HARD:
            problems.append(f"{where} is a user-defined link (type {info.type})")
        else:
            obj = h5py.h5o.open(f.id, name)
            if isinstance(obj, h5py.h5d.DatasetID):
                plist = obj.get_create_plist()
                if plist.get_external_count():
                    files = [plist.get_external(i)[0].decode(errors="replace")
                             for i in range(plist.get_external_count())]  # fmt: skip
                    problems.append(f"{where} stores its data in external file(s) {files}")
                elif plist.get_layout() == h5py.h5d.VIRTUAL:
                    files = sorted({plist.get_virtual_filename(i)
                                    for i in range(plist.get_virtual_count())})  # fmt: skip
                    problems.append(f"{where} is a virtual dataset mapping file(s) {files}")
        return None if len(problems) < 5 else True  # stop after a few

    f.id.links.visit(visit, info=True)
    if problems:
        raise DemoFormatError(
            f"{path}: refused, the file refers to data outside itself, which a demo file never "
            f"does (it could read any file on this machine): {'; '.join(problems)}"
        )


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
        copy = keep_existing and self.path.exists()
        if copy:
            ensure_free_space(self.path, self.path.stat().st_size, "copying the file to append")
        self.tmp_path = atomic.temp_path(self.path)
        if copy:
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
