"""Atomic file writes: every file StageGym writes goes to a temporary file beside its target,
which then replaces it (``os.replace``), so a reader or a crash never sees half a file.

The temporary file is always named ``.<name>.<pid>.<random>.partial`` (:func:`temp_path`):
hidden, git-ignored (``*.partial``), unique per writer, and carrying the writer's process id
so that a later writer can tell a live writer's file from a killed one's
(:func:`stale_temp_files`; the demo writer recovers episodes from those).

- :func:`atomic_path`: a context manager yielding the temporary path, for libraries that
  write by path (h5py, imageio, matplotlib, torch); committed on a clean exit, deleted on an
  exception.
- :func:`atomic_open`: the same, yielding an open file object (flushed and fsynced).
- :func:`write_text`, :func:`write_bytes`, :func:`write_json`: one-call forms.
- :func:`replace`: the commit step alone (gives the file the mode ``open()`` would).
- :func:`ensure_free_space`: a clear ``ENOSPC`` error before a write that would not fit
  (libraries that write by path, HDF5 and torch, fail badly on a full disk);
  :func:`write_errors`: the same message for a write that fails all the same;
  :func:`disk_full_message`: the one line a command prints for either.

Example:
    >>> import json, os, tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> write_json(folder / "sub" / "state.json", {"step": 3}) == folder / "sub" / "state.json"
    True
    >>> json.loads((folder / "sub" / "state.json").read_text())
    {'step': 3}
    >>> try:
    ...     with atomic_open(folder / "notes.txt") as f:
    ...         _ = f.write("half a file")
    ...         raise KeyboardInterrupt
    ... except KeyboardInterrupt:
    ...     pass
    >>> sorted(os.listdir(folder))  # the interrupted write left nothing behind
    ['sub']
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

__all__ = [
    "FREE_SPACE_MARGIN",
    "TEMP_SUFFIX",
    "atomic_open",
    "atomic_path",
    "check_output_file",
    "discard",
    "disk_full_message",
    "ensure_free_space",
    "replace",
    "stale_temp_files",
    "temp_owner",
    "temp_path",
    "write_bytes",
    "write_errors",
    "write_json",
    "write_text",
]

TEMP_SUFFIX = ".partial"
"""The ending of every temporary file (git-ignored)."""

PathLike = str | os.PathLike[str]


def check_output_file(path: PathLike) -> Path:
    """``path`` as a ``Path`` if a file can be written there, checked before any work that
    ends by writing it: an ``IsADirectoryError`` if it is a folder, a
    ``NotADirectoryError`` if one of its parents is a file (missing parents are fine: writers
    make them).

    Example:
        >>> import tempfile
        >>> check_output_file(tempfile.gettempdir())  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        IsADirectoryError: /...: is a folder; name a file to write (say /.../out.hdf5)
    """
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(
            f"{path}: is a folder; name a file to write (say {path / 'out'}"
            f"{path.suffix or '.hdf5'})"
        )
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise NotADirectoryError(f"{path}: cannot be written, {parent} is a file")
            break
    return path


#: room kept free beyond an estimate: HDF5 metadata, chunk indexes, the file system's own
FREE_SPACE_MARGIN = 4 * 2**20


def ensure_free_space(path: PathLike, needed: int, what: str) -> None:
    """Raise ``OSError(ENOSPC)`` naming ``path`` unless its folder has ``needed`` bytes (plus
    :data:`FREE_SPACE_MARGIN`) free. Writes that hit a full disk fail badly in the libraries
    that write by path (a segmentation fault in h5py's flush, torch's ``unexpected pos``
    naming neither the file nor the cause), so writers check first.

    Example:
        >>> import tempfile
        >>> ensure_free_space(tempfile.mkdtemp() + "/x.hdf5", 1, "a test")  # plenty free
        >>> ensure_free_space(tempfile.mkdtemp() + "/x.hdf5", 2**62, "a test")
        Traceback (most recent call last):
        ...
        OSError: [Errno 28] No space left on device: ... needs about 4194304.0 TiB for a test ...
    """
    folder = Path(path).parent
    existing = next((p for p in (folder, *folder.parents) if p.exists()), Path.cwd())
    free = shutil.disk_usage(existing).free
    if free < needed + FREE_SPACE_MARGIN:
        raise OSError(
            errno.ENOSPC,
            f"No space left on device: {path} needs about {_size(needed)} for {what} and "
            f"{_size(FREE_SPACE_MARGIN)} to spare, {_size(free)} are free in {folder}; nothing "
            "was written (free some space, or write elsewhere)",
        )


@contextlib.contextmanager
def write_errors(path: PathLike, what: str) -> Iterator[None]:
    """Re-raise a write of ``path`` that failed for a reason of the system (a full disk, a
    quota, an I/O error) as an ``OSError`` of that errno naming ``path`` and ``what``, even
    when the library doing the writing reports something else: torch's zip writer, handed a
    file object, turns the ``ENOSPC`` it met into ``RuntimeError: ... unexpected pos``.

    Example:
        >>> import errno, tempfile
        >>> try:
        ...     with write_errors(tempfile.gettempdir() + "/c.pt", "a checkpoint"):
        ...         try:
        ...             raise OSError(errno.ENOSPC, "No space left on device")
        ...         except OSError:
        ...             raise RuntimeError("unexpected pos 704 vs 598")
        ... except OSError as exc:
        ...     print(exc.errno == errno.ENOSPC, exc.strerror)  # doctest: +ELLIPSIS
        True No space left on device: /.../c.pt: writing a checkpoint failed (... free in /...)
    """
    try:
        yield
    except (OSError, RuntimeError) as exc:
        cause = _system_error(exc)
        if cause is None:
            raise
        folder = Path(path).parent
        free = shutil.disk_usage(folder).free if folder.exists() else None
        room = "" if free is None else f" ({_size(free)} free in {folder})"
        raise OSError(
            cause.errno, f"{os.strerror(cause.errno)}: {path}: writing {what} failed{room}"
        ) from exc


def disk_full_message(exc: OSError) -> str | None:
    """The one line a command prints for ``exc`` when it is a full disk or quota
    (``ENOSPC``, ``EDQUOT``): the writers' own message (:func:`ensure_free_space`,
    :func:`write_errors`), which names the file, or errno's with the file; ``None`` for any
    other error.

    Example:
        >>> import errno
        >>> disk_full_message(OSError(errno.ENOSPC, "No space left on device", "/tmp/x.hdf5"))
        'No space left on device: /tmp/x.hdf5'
        >>> disk_full_message(OSError(errno.EACCES, "Permission denied")) is None
        True
    """
    if exc.errno not in (errno.ENOSPC, errno.EDQUOT):
        return None
    return exc.strerror if exc.filename is None else f"{exc.strerror}: {exc.filename}"


def _system_error(exc: BaseException | None) -> OSError | None:
    """The first ``OSError`` with an errno in ``exc``'s chain of causes, or ``None``."""
    while exc is not None:
        if isinstance(exc, OSError) and exc.errno:
            return exc
        exc = exc.__cause__ or exc.__context__
    return None


def _size(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024:
            return f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} TiB"


def temp_path(path: PathLike, *, directory: bool = False) -> Path:
    """Create and return a fresh, empty temporary file (or folder) for ``path``, beside it:
    ``.<name>.<pid>.<random>.partial``. Parent folders are made as needed. A file's
    ``path`` must not be a folder (:func:`check_output_file`)."""
    path = Path(path) if directory else check_output_file(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    prefix, where = f".{path.name}.{os.getpid()}.", path.parent
    if directory:
        return Path(tempfile.mkdtemp(prefix=prefix, suffix=TEMP_SUFFIX, dir=where))
    fd, tmp = tempfile.mkstemp(prefix=prefix, suffix=TEMP_SUFFIX, dir=where)
    os.close(fd)
    return Path(tmp)


def temp_owner(tmp: PathLike, path: PathLike) -> int | None:
    """The process id in the name of ``tmp``, a temporary file of ``path``; ``None`` when it
    has none (files named before names carried it)."""
    name, target = Path(tmp).name, Path(path).name
    if not (name.startswith(f".{target}.") and name.endswith(TEMP_SUFFIX)):
        return None
    pid = name[len(target) + 2 :].split(".", 1)[0]
    return int(pid) if pid.isdigit() and int(pid) > 0 else None


def _alive(pid: int | None) -> bool:
    if pid is None:
        return False
    if pid == os.getpid():
        return True  # maybe another writer of this process, still open
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # another user's live process
    return True


def stale_temp_files(path: PathLike) -> list[Path]:
    """The temporary files of ``path`` whose writers are gone (killed mid-write), oldest
    first; a live writer's are left out."""
    import glob

    path = Path(path)
    found = [
        tmp
        for tmp in path.parent.glob(f".{glob.escape(path.name)}.*{TEMP_SUFFIX}")
        if not _alive(temp_owner(tmp, path))
    ]
    return sorted(found, key=lambda p: p.stat().st_mtime_ns)


def replace(tmp: PathLike, path: PathLike) -> Path:
    """Move the finished ``tmp`` over ``path`` (atomic on POSIX), giving a file the mode a
    plain ``open()`` would (``mkstemp`` makes it private, 0600)."""
    tmp, path = Path(tmp), Path(path)
    if tmp.is_file():
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
    os.replace(tmp, path)
    return path


def discard(tmp: PathLike) -> None:
    """Delete the temporary file or folder ``tmp`` (gone already is fine)."""
    tmp = Path(tmp)
    if tmp.is_dir():
        shutil.rmtree(tmp, ignore_errors=True)
    else:
        tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def atomic_path(path: PathLike, *, copy_existing: bool = False) -> Iterator[Path]:
    """Yield a temporary path to write ``path``'s new content to; on a clean exit it replaces
    ``path``, on an exception it is deleted and ``path`` is left as it was.

    The temporary name ends in ``.partial``, not ``path``'s suffix: tell libraries that pick
    a format from the name which one to write (``savefig(..., format="png")``; for mp4,
    :func:`stagegym.video.write_mp4`, which sets the container itself). With
    ``copy_existing`` the temporary file starts as a copy of ``path`` (for in-place edits
    such as appending to an HDF5 file).

    Example:
        >>> import tempfile, pathlib
        >>> target = pathlib.Path(tempfile.mkdtemp()) / "a.bin"
        >>> with atomic_path(target) as tmp:
        ...     _ = tmp.write_bytes(b"abc")
        >>> target.read_bytes()
        b'abc'
    """
    path = Path(path)
    tmp = temp_path(path)
    try:
        if copy_existing and path.exists():
            shutil.copyfile(path, tmp)
        yield tmp
    except BaseException:
        discard(tmp)
        raise
    replace(tmp, path)


@contextlib.contextmanager
def atomic_open(path: PathLike, mode: str = "w", **kwargs: Any) -> Iterator[IO[Any]]:
    """``open(path, mode)`` on a temporary file that replaces ``path`` once the block ends
    cleanly (flushed and fsynced first, so the new content is on disk before it is visible).
    ``mode`` is ``"w"`` or ``"wb"``; keyword arguments go to :func:`open`."""
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_open writes a whole file: mode must be 'w' or 'wb', got {mode!r}")
    with atomic_path(path) as tmp, open(tmp, mode, **kwargs) as f:
        yield f
        f.flush()
        os.fsync(f.fileno())


def write_text(path: PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (parent folders made as needed)."""
    with atomic_open(path, "w") as f:
        f.write(text)
    return Path(path)


def write_bytes(path: PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically."""
    with atomic_open(path, "wb") as f:
        f.write(data)
    return Path(path)


def write_json(path: PathLike, data: Any) -> Path:
    """Write ``data`` as indented JSON to ``path`` atomically."""
    return write_text(path, json.dumps(data, indent=2))
