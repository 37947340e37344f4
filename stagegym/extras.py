"""The optional dependencies: which pip extra brings what, and the one error a missing one raises.

The core install (``pip install stagegym``: gymnasium, numpy, h5py, tqdm, rich, imageio) is
what ``import stagegym``, every task (given its simulator's extra), the built-in tasks and the
demo tools (``stagegym list``, ``info``, ``rollout``, ``demos ...``) need. The rest comes with
an extra (:data:`EXTRAS`); code that needs one of its modules imports it through
:func:`require`, or turns the ``ImportError`` of its own import into :func:`missing_extra`, so
a missing module is an :class:`~stagegym.errors.ExtraNotInstalledError` that names the extra,
never a bare ``No module named 'torch'``. The simulators' extras (``maniskill``,
``metaworld``, ...) are checked where a task is made (:func:`stagegym.core.require_simulator`).

Example:
    >>> require("numpy", "reward", "this example").__name__
    'numpy'
    >>> try:
    ...     require("no_such_module", "harness", "stagegym harness report")
    ... except ExtraNotInstalledError as exc:
    ...     for sentence in str(exc).split(". "):
    ...         print(sentence)
    stagegym harness report needs no_such_module (not installed)
    Install it with: pip install 'stagegym[harness]'
"""

from __future__ import annotations

import importlib
import importlib.util
from types import ModuleType

from stagegym.errors import ExtraNotInstalledError

__all__ = [
    "EXTRAS",
    "TORCH_CPU_HINT",
    "missing_extra",
    "require",
]

#: the extras of the code (pyproject.toml's optional-dependencies lists their packages), and
#: what each is for; ``all`` every extra but ``dev``, ``cluster`` and ``robomimic``
EXTRAS: dict[str, str] = {
    "torch": "torch alone: DemoDataset.torch_dataset() and sample(as_torch=True)",
    "reward": "the learned stage reward (stagegym.reward, stagegym.wrappers, `stagegym "
    "reward`): torch, matplotlib for its plots, scipy for its quality figures",
    "agent": "the DEMO3 agent (demo3_agent, `stagegym train demo3|tdmpc2|modem`): the "
    "reward extra and tensorboard",
    "baselines": "the SB3 baselines (stagegym.baselines, `stagegym train sac|ppo|...`): the "
    "reward extra, stable-baselines3 and tensorboard",
    "harness": "sweep spec files and reports of the benchmark harness: pyyaml, scipy, matplotlib",
    "lerobot": "pyarrow, for the parquet tables of `stagegym demos export-lerobot`",
}

#: pip resolves a bare ``torch`` to a CUDA build of several GB; said wherever torch is missing
TORCH_CPU_HINT = (
    "for a CPU-only torch, first: pip install torch --index-url "
    "https://download.pytorch.org/whl/cpu"
)


def missing_extra(
    module: str, extra: str, needed_by: str, cause: BaseException | None = None
) -> ExtraNotInstalledError:
    """The error to raise when ``module`` (of the pip ``extra``) cannot be imported by
    ``needed_by`` (a module, a command or a feature, as the user would name it); ``cause`` is
    the original ``ImportError``, quoted when the module is installed but fails to import."""
    try:
        installed = importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        installed = False
    why = f"failed to import: {cause}" if installed and cause is not None else "not installed"
    message = (
        f"{needed_by} needs {module} ({why}). Install it with: pip install 'stagegym[{extra}]'"
    )
    if module.split(".")[0] == "torch":
        message += f" ({TORCH_CPU_HINT})"
    return ExtraNotInstalledError(message, name=module)


def require(module: str, extra: str, needed_by: str) -> ModuleType:
    """Import and return ``module``, or raise :func:`missing_extra`'s error naming ``extra``.

    Example:
        >>> require("gymnasium", "reward", "this example").__name__
        'gymnasium'
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise missing_extra(module, extra, needed_by, exc) from exc
