"""Checkpoints that survive a crash and a corrupt file: the previous one is kept beside the
latest, and every file a resume reads is read through :func:`reading`, which turns a library's
own error (torch's zip reader, ``zipfile.BadZipFile``, SB3's ``AssertionError: No data
found``, ``UnpicklingError``, ``JSONDecodeError``) into a :class:`CheckpointError` naming the
file and the problem.

:func:`commit` moves a freshly written checkpoint (a file or a folder) into place and keeps
the one it replaces as :func:`previous_path` (``checkpoint.pt`` -> ``checkpoint.prev.pt``,
``checkpoint/`` -> ``checkpoint.prev/``); :func:`load_latest` loads the first of them that
loads, with a :class:`~stagegym.runlock.RunWarning` when it had to fall back.

Example:
    >>> import tempfile, pathlib
    >>> from stagegym.atomic import temp_path, write_json
    >>> run = pathlib.Path(tempfile.mkdtemp())
    >>> for step in (1, 2):
    ...     tmp = write_json(temp_path(run / "state.json"), {"step": step})
    ...     _ = commit(tmp, run / "state.json")
    >>> _ = (run / "state.json").write_text('{"step": ')  # a torn write
    >>> import warnings
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     state, used = load_latest(run / "state.json", read_json)
    >>> state, used.name, "resuming from" in str(caught[0].message)
    ({'step': 1}, 'state.prev.json', True)
"""

from __future__ import annotations

import contextlib
import json
import os
import pickle
import shutil
import warnings
import zipfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, TypeVar

from stagegym.atomic import temp_path
from stagegym.errors import CheckpointError, RunWarning

__all__ = [
    "commit",
    "load_latest",
    "previous_path",
    "read_json",
    "reading",
]

T = TypeVar("T")

# what the readers a resume uses raise on a truncated, empty or foreign file: torch.load
# (RuntimeError from its zip reader, UnpicklingError, EOFError), zipfile and numpy
# (BadZipFile, ValueError, OSError), SB3's load (AssertionError "No data found", ValueError),
# json (JSONDecodeError, a ValueError); KeyError/TypeError: a readable file of the wrong shape
READ_ERRORS: tuple[type[BaseException], ...] = (
    OSError,
    EOFError,
    ValueError,
    RuntimeError,
    AssertionError,
    KeyError,
    TypeError,
    pickle.UnpicklingError,
    zipfile.BadZipFile,
)


@contextlib.contextmanager
def reading(path: str | os.PathLike, what: str = "file") -> Iterator[None]:
    """Re-raise what reading ``path`` raises as a :class:`CheckpointError` naming it."""
    try:
        yield
    except CheckpointError:
        raise
    except FileNotFoundError as exc:
        raise CheckpointError(f"{path}: {what} missing") from exc
    except READ_ERRORS as exc:
        detail = str(exc)
        if len(detail) > 120:  # torch's zip reader adds a paragraph of advice
            detail = detail.split(". ")[0]
        raise CheckpointError(
            f"{path}: unreadable {what}, corrupt or truncated ({type(exc).__name__}: {detail})"
        ) from exc


def read_json(path: str | os.PathLike) -> Any:
    """``json.loads`` of ``path``, a :class:`CheckpointError` naming it if that fails."""
    with reading(path, "JSON file"):
        return json.loads(Path(path).read_text())


def previous_path(path: str | os.PathLike) -> Path:
    """Where :func:`commit` keeps the version ``path`` held before (``a.pt`` -> ``a.prev.pt``,
    ``checkpoint`` -> ``checkpoint.prev``)."""
    path = Path(path)
    return path.with_name(f"{path.stem}.prev{path.suffix}")


def commit(new: str | os.PathLike, path: str | os.PathLike) -> Path:
    """Move the complete file or folder ``new`` to ``path``, keeping what ``path`` held as
    :func:`previous_path` (so a checkpoint found corrupt later has one to fall back on).

    A file is never absent: the old one is hard-linked to the previous name before the new
    one replaces it, both steps atomic. A folder cannot be linked, so for a moment only the
    previous one exists; :func:`load_latest` then falls back to it.
    """
    new, path = Path(new), Path(path)
    prev = previous_path(path)
    if new.is_dir():
        shutil.rmtree(prev, ignore_errors=True)
        if path.exists():
            os.replace(path, prev)
    elif path.exists():
        link = temp_path(prev)
        link.unlink()  # os.link makes the name itself
        try:
            os.link(path, link)
        except OSError:  # no hard links here (some network/FUSE file systems): copy
            shutil.copy2(path, link)
        os.replace(link, prev)
    os.replace(new, path)
    return path


def load_latest(
    path: str | os.PathLike,
    load: Callable[[Path], T],
    candidates: Sequence[str | os.PathLike] = (),
) -> tuple[T, Path]:
    """``load(p)`` of the first of ``path``, its :func:`previous_path` (and any further
    ``candidates``) that exists and loads; a :class:`RunWarning` names what was skipped and
    why. ``load`` signals a bad file by raising :class:`CheckpointError` (see
    :func:`reading`); none left is a :class:`CheckpointError` listing each problem, and
    none existing is a :class:`FileNotFoundError`."""
    path = Path(path)
    problems: list[str] = []
    options = [path, previous_path(path), *map(Path, candidates)]
    for option in options:
        if not option.exists():
            if option == path:  # a crash while a folder checkpoint was swapped in
                problems.append(f"{path}: missing")
            continue
        try:
            value = load(option)
        except CheckpointError as exc:
            problems.append(str(exc))
            continue
        if problems:
            warnings.warn(
                f"{'; '.join(problems)}; resuming from {option} instead", RunWarning, stacklevel=2
            )
        return value, option
    if problems == [f"{path}: missing"]:
        raise FileNotFoundError(f"no checkpoint at {path} (nor {previous_path(path)})")
    raise CheckpointError(
        f"no readable checkpoint to resume from: {'; '.join(problems)}; remove the run "
        "folder or pass another --run-name to start over"
    )
