"""Every exception and warning StageGym raises, in one place (like ``gymnasium.error``).

All errors derive from :class:`StageGymError` and all warnings from :class:`StageGymWarning`,
so ``except StageGymError`` catches anything StageGym raises on purpose. Each class also keeps
the built-in base a caller would expect (:class:`UnknownTaskError` is a ``KeyError``,
:class:`DemoNotFoundError` a ``FileNotFoundError``, ...). Import them from here (the
packages ``stagegym``, ``stagegym.demos`` and ``stagegym.harness`` also export their own).

This module imports nothing from StageGym at import time, so any module can import it.

Example:
    >>> import stagegym
    >>> try:
    ...     stagegym.get_spec("PegInsertio")
    ... except StageGymError as exc:
    ...     print(type(exc).__name__, isinstance(exc, KeyError))
    ...     print(str(exc).split(".")[0])
    UnknownTaskError True
    Unknown StageGym task 'PegInsertio'
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

__all__ = [
    "CheckpointError",
    "DemoError",
    "DemoFormatError",
    "DemoMismatchError",
    "DemoNotFoundError",
    "DemoReplayError",
    "DifferentRunError",
    "ExtraNotInstalledError",
    "HarnessError",
    "MujocoGLError",
    "RendererForkError",
    "ResultsError",
    "RunLockedError",
    "RunWarning",
    "SimulatorNotInstalledError",
    "SpecError",
    "StageGymError",
    "StageGymWarning",
    "UnknownMethodError",
    "UnknownTaskError",
    "VulkanUnavailableError",
]


class StageGymError(Exception):
    """Base class of every error StageGym raises on purpose."""


class StageGymWarning(UserWarning):
    """Base class of every warning StageGym issues."""


class _UnknownNameError(StageGymError, KeyError, LookupError):
    """A name missing from one of StageGym's registries; the message suggests known names."""

    def __str__(self) -> str:  # KeyError would print the message in quotes
        return str(self.args[0]) if self.args else ""


# --- optional dependencies, tasks and simulators (stagegym.extras, specs, core, envs) ---


class UnknownTaskError(_UnknownNameError):
    """A task id that is not in the table; the message names the closest known ids."""


class ExtraNotInstalledError(StageGymError, ImportError):
    """An optional dependency is not installed (torch, SB3, scipy ...); the message names the
    pip extra that installs it (:func:`stagegym.extras.require`)."""


class SimulatorNotInstalledError(ExtraNotInstalledError):
    """The simulator behind a task is not installed; the message names the pip extra."""


class RendererForkError(StageGymError, RuntimeError):
    """A rendering env was asked for in a process forked after its parent had rendered.

    Neither SAPIEN's Vulkan renderer nor MuJoCo's OpenGL contexts survive ``fork()``: the
    child would crash or wait forever on its first frame. The message names the fix (the
    ``spawn`` start method)."""


class MujocoGLError(StageGymError, RuntimeError):
    """No headless OpenGL backend works for MuJoCo rendering."""


class VulkanUnavailableError(StageGymError, RuntimeError):
    """SAPIEN found no usable Vulkan device; the message says what to install."""


# --- demonstrations (stagegym.demos) ---


class DemoError(StageGymError):
    """Base class of every error raised by :mod:`stagegym.demos`."""


class DemoNotFoundError(DemoError, FileNotFoundError):
    """The demo file (or the shipped dataset of a task) does not exist."""


class DemoFormatError(DemoError, ValueError):
    """A file that is not a readable StageGym demo file: truncated, corrupt, another format,
    a newer format version or inconsistent contents. The message names the file."""


class DemoMismatchError(DemoError, ValueError):
    """A demo file that does not fit an env (id, spaces, image size, stage count)."""


class DemoReplayError(DemoError, RuntimeError):
    """Replaying (re-rendering) an episode failed in the env; the message names the file,
    the episode and its seed, and the original error is the ``__cause__``."""


# --- training runs (stagegym.runlock, stagegym.checkpoints, stagegym.evaluation) ---


class RunWarning(StageGymWarning):
    """Something a run works around and reports (a stale lock, a corrupt checkpoint, a
    failed compilation that it runs eagerly instead)."""


class RunLockedError(StageGymError, RuntimeError):
    """The run folder (or, with ``lock_path``, the file) is held by another live process
    (``pid`` on ``host``)."""

    def __init__(
        self,
        run_dir: Path,
        holder: dict[str, Any],
        lock_path: Path | None = None,
        hint: str | None = None,
    ) -> None:
        self.run_dir, self.pid, self.host = run_dir, holder.get("pid"), holder.get("host")
        since = holder.get("started")
        when = f" since {time.strftime('%H:%M:%S %d %b', time.localtime(since))}" if since else ""
        if lock_path is None:
            lock_path = run_dir / "run.lock"
        name = lock_path.name
        held = run_dir / name[1:-5] if name.startswith(".") and name.endswith(".lock") else run_dir
        hint = hint or "wait for that run to end or stop it, or use another --run-name"
        super().__init__(
            f"{held} is in use by pid {self.pid} on host {self.host}{when} (lock file "
            f"{lock_path}); {hint}"
        )


class CheckpointError(StageGymError, RuntimeError):
    """A checkpoint or run file that cannot be read; the message names the file."""


class DifferentRunError(StageGymError, ValueError):
    """``--resume`` with a configuration that differs from the run's ``config.json`` in a
    field that makes the run what it is; the message names each field, then and now."""


class ResultsError(StageGymError, ValueError):
    """A ``results.json`` that is missing, unreadable or lacks the fields
    :mod:`stagegym.evaluation` requires."""


# --- the benchmark harness (stagegym.harness) ---


class UnknownMethodError(_UnknownNameError):
    """A method name that is not in the harness's method registry; the message lists the
    known ones."""


class SpecError(StageGymError, ValueError):
    """A sweep spec (file or flags) with a missing, unknown or malformed field."""


class HarnessError(StageGymError, RuntimeError):
    """A sweep that cannot be run as asked (missing Ray, unknown backend ...)."""
