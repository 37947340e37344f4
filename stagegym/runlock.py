"""One trainer per run folder: a lock file in the folder holding the trainer's pid and host.

Two trainers writing one run folder interleave their CSV rows, checkpoints and episodes into
a run that is neither of them, and both exit 0. Every trainer (``python -m
demo3_agent.train``, ``python -m stagegym.baselines.train``) therefore holds
``<run>/run.lock`` while it runs: a second one gets :class:`RunLockedError` naming the folder
and the live process. The lock is an ``flock`` on the file, which the kernel drops when its
process dies however it dies (``SIGKILL`` included), so a lock left by a killed trainer is
recognised as stale, reported in a :class:`RunWarning` and taken over; the pid and host in the
file are what the messages report, and a pid still alive on this host is refused even where
the file system ignores ``flock``.

Example:
    >>> import tempfile
    >>> run = tempfile.mkdtemp()
    >>> with RunLock(run) as lock:
    ...     try:
    ...         RunLock(run).acquire()
    ...     except RunLockedError as exc:
    ...         print("refused:", exc.pid == lock.pid)
    refused: True
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import socket
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from types import TracebackType
from typing import Any

from stagegym.errors import RunLockedError, RunWarning

__all__ = [
    "LOCK_FILE",
    "RunLock",
    "file_lock",
]

LOCK_FILE = "run.lock"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, someone else's
        return True
    return True


class RunLock:
    """The lock of one run folder (created if needed); a context manager, or
    :meth:`acquire` / :meth:`release`. ``lock_file`` names the lock inside the folder and
    ``hint`` what the refusal suggests (:func:`file_lock` locks one file this way)."""

    def __init__(
        self, run_dir: str | os.PathLike, lock_file: str = LOCK_FILE, hint: str | None = None
    ) -> None:
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / lock_file
        self.hint = hint
        self.pid, self.host = os.getpid(), socket.gethostname()
        self._fd: int | None = None

    def acquire(
        self, *, wait: bool = False, on_wait: Callable[[dict[str, Any]], None] | None = None
    ) -> RunLock:
        """Take the lock, or raise :class:`RunLockedError`; a stale lock is taken over with
        a :class:`RunWarning`. ``wait``: block until the holder releases it instead (for a
        shared result that one process makes and the others then read), calling
        ``on_wait`` with the holder's record once, before blocking."""
        self.run_dir.mkdir(parents=True, exist_ok=True)
        told = False
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                holder = self._read(fd)
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except OSError as exc:
                    if exc.errno not in (errno.EAGAIN, errno.EACCES):
                        raise
                    # the holder may not have written its pid yet: read once more
                    time.sleep(0.05)
                    holder = self._read(fd) or holder
                    if not wait:
                        raise RunLockedError(self.run_dir, holder, self.path,
                                             self.hint) from None  # fmt: skip
                    if on_wait is not None and not told:
                        on_wait(holder)
                        told = True
                    fcntl.flock(fd, fcntl.LOCK_EX)
                # a releasing holder unlinks the file: a lock on that inode locks nothing
                if os.fstat(fd).st_ino != os.stat(self.path).st_ino:
                    os.close(fd)
                    continue
            except FileNotFoundError:  # unlinked between open and stat: try again
                os.close(fd)
                continue
            except BaseException:
                os.close(fd)
                raise
            break
        holder = self._read(fd)
        pid = holder.get("pid")
        if isinstance(pid, int) and pid != self.pid:
            if holder.get("host") == self.host and _pid_alive(pid):
                os.close(fd)  # flock ignored by this file system, but the holder is alive
                raise RunLockedError(self.run_dir, holder, self.path, self.hint)
            warnings.warn(
                f"{self.path}: stale lock of pid {pid} on host {holder.get('host')} (that "
                "process is gone, killed or crashed); taking it over",
                RunWarning,
                stacklevel=2,
            )
        record = {"pid": self.pid, "host": self.host, "started": time.time()}
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(record).encode(), 0)
        self._fd = fd
        return self

    def release(self) -> None:
        """Remove the lock file and drop the lock (unlink first, so that nobody locks the
        file in between and keeps a lock on a removed inode)."""
        if self._fd is None:
            return
        self.path.unlink(missing_ok=True)
        os.close(self._fd)
        self._fd = None

    @staticmethod
    def _read(fd: int) -> dict[str, Any]:
        try:
            data = json.loads(os.pread(fd, 4096, 0) or b"{}")
        except ValueError:  # half written by a holder killed mid-write
            return {}
        return data if isinstance(data, dict) else {}

    def __enter__(self) -> RunLock:
        return self.acquire()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.release()


def file_lock(path: str | os.PathLike) -> RunLock:
    """The lock of one output file: ``.<name>.lock`` beside it, so that two writers of the
    same file do not interleave their episodes.

    Example:
        >>> import tempfile
        >>> target = Path(tempfile.mkdtemp()) / "demos.hdf5"
        >>> with file_lock(target):
        ...     try:
        ...         file_lock(target).acquire()
        ...     except RunLockedError as exc:
        ...         print(str(exc).split(" is in use")[0] == str(target))
        True
    """
    path = Path(path)
    return RunLock(path.parent, f".{path.name}.lock",
                   hint="wait for that writer to finish, or write another file")  # fmt: skip
