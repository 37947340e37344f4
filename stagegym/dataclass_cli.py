"""Command-line flags from a config dataclass, its field docstrings as their help.

The training entry points (``python -m demo3_agent.train``, ``python -m
stagegym.baselines.train``) keep every setting in one typed dataclass with a docstring under
each field; this module turns such a class into ``--flag`` options (``seed_steps`` ->
``--seed-steps``) and parses the given ones back into typed values, so that the flags, their
help and the config never drift apart.

Example:
    >>> from dataclasses import dataclass
    >>> @dataclass
    ... class Config:
    ...     steps: int = 100
    ...     '''Environment interactions.'''
    ...     device: str | None = None
    ...     '''``None``: the best available.'''
    >>> import argparse
    >>> parser = argparse.ArgumentParser()
    >>> add_dataclass_arguments(parser, Config)
    >>> parse_dataclass_args(parser.parse_args(["--steps", "5e3"]), Config)
    {'steps': 5000}

(A class typed at a prompt has no source to read its docstrings from, so this example's flags
have no help text; a class in a module gets its field docstrings as help.)
"""

from __future__ import annotations

import argparse
import ast
import contextlib
import dataclasses
import inspect
import itertools
import sys
import textwrap
import warnings
from collections.abc import Iterable, Iterator
from typing import Any, TypeVar

T = TypeVar("T")

__all__ = [
    "add_dataclass_arguments",
    "dataclass_from_dict",
    "field_docs",
    "parse_config",
    "parse_dataclass_args",
    "parse_field_value",
    "training_errors",
    "training_parser",
]

_TRUE, _FALSE = ("1", "true", "yes", "on"), ("0", "false", "no", "off")


def field_docs(cls: type) -> dict[str, str]:
    """``{field: docstring}`` for the string literals written right under a class's fields."""
    try:
        source = textwrap.dedent(inspect.getsource(cls))
    except (OSError, TypeError):  # no source (an interactive class): no help text
        return {}
    body = ast.parse(source).body[0].body  # type: ignore[attr-defined]
    docs: dict[str, str] = {}
    for node, following in itertools.pairwise(body):
        if (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and isinstance(following, ast.Expr)
            and isinstance(following.value, ast.Constant)
            and isinstance(following.value.value, str)
        ):
            docs[node.target.id] = " ".join(following.value.value.split())
    return docs


def _kind(field: dataclasses.Field) -> str:
    return field.type if isinstance(field.type, str) else getattr(field.type, "__name__", "")


def parse_field_value(field: dataclasses.Field, text: str) -> Any:
    """The typed value of ``text`` for ``field`` (bool, int, float, ``None``, else str)."""
    kind = _kind(field)
    if text.lower() == "none" and "None" in kind:
        return None
    if "bool" in kind:
        if text.lower() in _TRUE:
            return True
        if text.lower() in _FALSE:
            return False
        raise argparse.ArgumentTypeError(f"--{field.name}: expected a boolean, got {text!r}")
    try:
        if kind.startswith("int"):
            number = float(text)  # "5e3" is a natural way to write 5000 steps
            if not number.is_integer():
                raise ValueError(text)
            return int(number)
        if kind.startswith("float"):
            return float(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(
            f"--{field.name.replace('_', '-')}: expected {kind}, got {text!r}"
        ) from exc
    return text


def add_dataclass_arguments(
    parser: argparse.ArgumentParser, cls: type, skip: Iterable[str] = ()
) -> None:
    """One ``--flag`` per field of ``cls`` (default ``None``: the dataclass default holds)."""
    docs, skipped = field_docs(cls), set(skip)
    for field in dataclasses.fields(cls):
        if field.name in skipped:
            continue
        default = field.default if field.default is not dataclasses.MISSING else "(required)"
        text = docs.get(field.name, "")
        parser.add_argument(
            "--" + field.name.replace("_", "-"),
            dest=field.name,
            default=None,
            metavar=_kind(field).split("[")[0].split(" ")[0].upper() or "VALUE",
            help=f"{text} (default: {default!r})".replace("%", "%%").strip(),
        )


def training_parser(
    prog: str, description: str, cls: type, skip: Iterable[str] = ()
) -> argparse.ArgumentParser:
    """The command line every training entry point shares (the flag contract the benchmark
    harness launches): one flag per config field, ``--resume`` and ``--no-progress``."""
    parser = argparse.ArgumentParser(prog=prog, description=description)
    add_dataclass_arguments(parser, cls, skip=skip)
    parser.add_argument("--resume", action="store_true", help="continue the run in run-dir")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bars")
    return parser


class TrainingFailure:
    """What :func:`training_errors` caught: ``code`` is the exit status (0: nothing)."""

    code: int = 0

    def __bool__(self) -> bool:
        return self.code != 0


@contextlib.contextmanager
def training_errors(parser: argparse.ArgumentParser) -> Iterator[TrainingFailure]:
    """Report the run-folder problems a user can meet (another trainer holds the folder, an
    earlier run there without ``--resume``, a ``--resume`` of a different run, no readable
    checkpoint, a full disk) and the demo files it cannot use (missing, malformed, empty:
    :class:`~stagegym.errors.DemoError`) as ``<prog>: error: <message>`` and exit status 1
    instead of a traceback, and the trainers' own warnings (:class:`~stagegym.errors.RunWarning`:
    a stale lock, a fallback checkpoint) as ``<prog>: warning: <message>``. The body's
    exception is swallowed: check the yielded failure."""
    from stagegym.atomic import disk_full_message
    from stagegym.errors import (
        CheckpointError,
        DemoError,
        DifferentRunError,
        RunLockedError,
        RunWarning,
    )

    failure = TrainingFailure()
    with warnings.catch_warnings():
        show = warnings.showwarning

        def show_warning(
            message: Warning | str,
            category: type[Warning],
            filename: str,
            lineno: int,
            file: Any = None,
            line: str | None = None,
        ) -> None:
            if issubclass(category, RunWarning):
                print(f"{parser.prog}: warning: {message}", file=sys.stderr)
            else:
                show(message, category, filename, lineno, file, line)

        warnings.showwarning = show_warning
        try:
            yield failure
        except (
            RunLockedError,
            CheckpointError,
            DifferentRunError,
            DemoError,
            FileExistsError,
        ) as exc:
            print(f"{parser.prog}: error: {exc}", file=sys.stderr)
            failure.code = 1
        except OSError as exc:
            message = disk_full_message(exc)
            if message is None:
                raise
            print(f"{parser.prog}: error: {message}", file=sys.stderr)
            failure.code = 1


def parse_dataclass_args(args: argparse.Namespace, cls: type) -> dict[str, Any]:
    """The fields of ``cls`` given on the command line, typed (absent ones left out)."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    return {
        name: parse_field_value(fields[name], raw)
        for name, raw in vars(args).items()
        if name in fields and raw is not None
    }


def parse_config(
    parser: argparse.ArgumentParser, cls: type[T], argv: list[str] | None = None
) -> tuple[T, argparse.Namespace]:
    """Parse ``argv`` and build ``cls`` from the flags given; a bad value (or one the config
    rejects in its ``__post_init__``) is a usage error naming it, not a traceback."""
    args = parser.parse_args(argv)
    try:
        return cls(**parse_dataclass_args(args, cls)), args
    except (argparse.ArgumentTypeError, ValueError) as exc:
        parser.error(str(exc))


def dataclass_from_dict(cls: type[T], data: dict[str, Any]) -> T:
    """``cls(**data)``, naming the keys ``cls`` has no field for (a config saved by another
    version, a typo in a hand-written file)."""
    known = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(f"unknown {cls.__name__} keys: {unknown}")
    return cls(**data)
