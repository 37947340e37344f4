"""The ``stagegym`` command line.

``stagegym list`` prints the task table, ``stagegym info <id>`` one task's spaces, stages and
docstring, ``stagegym train METHOD`` one run of a method (``demo3``, ``sac``, ...). Other
commands (``demos``, ``reward``, ``harness``, ``train``, ``gallery``) live beside the code
they drive and are attached here.
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import os
import re
import sys
import textwrap
from collections.abc import Sequence

from rich.console import Console
from rich.table import Table

from stagegym.errors import ExtraNotInstalledError, UnknownTaskError
from stagegym.specs import TASKS, get_spec

__all__ = ["main"]

#: modules that add a subcommand: each defines ``add_parser(subparsers)``
_SUBCOMMAND_MODULES = (
    "stagegym.rollout",
    "stagegym.demos.cli",
    "stagegym.reward.cli",
    "stagegym.harness.cli",
    "stagegym.harness.train_cli",
    "stagegym.gallery",
)


def _cmd_list(args: argparse.Namespace) -> int:
    header = ("id", "simulator", "N", "stages", "cameras", "image", "A", "demos", "ok")
    rows = [
        (
            spec.id,
            spec.simulator,
            str(spec.num_stages),
            ", ".join(spec.stage_names),
            "+".join(spec.cameras),
            str(spec.image_size),
            str(spec.action_dim),
            str(spec.paper_demos or "-"),
            "installed" if spec.is_installed() else f"pip install 'stagegym[{spec.extra}]'",
        )
        for spec in TASKS.values()
    ]
    if args.width is None and not sys.stdout.isatty():
        # piped or redirected: tab-separated rows with nothing cut to fit a width
        for row in (header, *rows):
            print("\t".join(row))
        return 0
    table = Table(title="StageGym tasks")
    for column in header:
        table.add_column(column)
    for row in rows:
        table.add_row(*row)
    Console(width=args.width).print(table)
    return 0


_ROLE = re.compile(r":[a-z]+:`(~?)([^`]+)`")
_HEADING = re.compile(r"^\*\*([^*]+?):?\*\*:?\s*")


def _plain(text: str) -> str:
    """``text`` without reST markup: roles (``:class:`~a.B``` -> ``B``), ``**``, backticks."""
    text = _ROLE.sub(lambda m: m.group(2).rsplit(".", 1)[-1] if m.group(1) else m.group(2), text)
    text = text.replace("**", "")
    return text.replace("``", "").replace("`", "")


def readable_docstring(doc: str, width: int = 80) -> list[tuple[str, str]]:
    """A task docstring as ``(kind, text)`` blocks for a terminal: ``"heading"`` (a paragraph's
    leading ``**Heading:**``, or a line ending in ``:`` before an indented block), ``"text"``
    (a paragraph refilled to ``width``, markup stripped) and ``"code"`` (indented lines kept
    as they are, less doctest directives).

    Example:
        >>> readable_docstring("Lift it.\\n\\n**Stages:** (1) ``grasped``;\\n(2) ``success``.", 30)
        [('text', 'Lift it.'), ('heading', 'Stages'), ('text', '(1) grasped; (2) success.')]
    """
    blocks: list[tuple[str, str]] = []
    for paragraph in re.split(r"\n\s*\n", inspect.cleandoc(doc or "")):
        lines = paragraph.splitlines()
        prose = [line for line in lines if not line.startswith((" ", "\t"))]
        code = [line for line in lines if line.startswith((" ", "\t"))]
        if code and prose == lines[: len(prose)]:  # "Example:" then an indented block
            if prose:
                blocks.append(("heading", _plain(" ".join(prose)).rstrip(":")))
            kept = [re.sub(r"\s*# doctest:.*$", "", line) for line in code]
            blocks.append(("code", textwrap.dedent("\n".join(kept))))
            continue
        text = " ".join(line.strip() for line in lines)
        heading = _HEADING.match(text)
        if heading:
            blocks.append(("heading", _plain(heading.group(1)).strip()))
            text = text[heading.end() :]
        if text:
            blocks.append(("text", textwrap.fill(_plain(text), width=width)))
    return blocks


def _cmd_info(args: argparse.Namespace) -> int:
    spec = get_spec(args.id)
    cls = spec.task_class()
    out = Console(width=args.width)
    out.print(f"[bold]{spec.id}[/bold]  ({spec.simulator} {spec.backend_id})")
    out.print(f"stages (N={spec.num_stages}): {', '.join(spec.stage_names)}")
    out.print(
        f"cameras: {', '.join(spec.cameras)} at {spec.image_size} px; action dim "
        f"{spec.action_dim}; action repeat {spec.action_repeat}; horizon {spec.horizon}; "
        f"paper demos {spec.paper_demos or '-'}"
    )
    if args.spaces:
        import gymnasium as gym

        try:
            env = gym.make(spec.id)
        # a simulator not installed (ImportError) or unable to render here (MujocoGLError, a
        # RuntimeError): the rest is still worth reading
        except (ImportError, RuntimeError) as exc:
            out.print(f"spaces: not shown: {exc}", markup=False, highlight=False)
        else:
            out.print(f"observation_space: {env.observation_space}", markup=False)
            out.print(f"action_space: {env.action_space}", markup=False)
            env.close()
    previous = None
    for kind, text in readable_docstring(cls.__doc__ or "", width=max(20, out.width)):
        if previous != "heading":  # a heading sits on its paragraph
            out.print()
        previous = kind
        style = "bold" if kind == "heading" else None
        out.print(text, style=style, markup=False, highlight=False, soft_wrap=True)
    return 0


def build_parser() -> argparse.ArgumentParser:
    from stagegym import __version__

    parser = argparse.ArgumentParser(prog="stagegym", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"stagegym {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("list", help="print the task table")
    p.add_argument("--width", type=int, default=None, help="console width")
    p.set_defaults(func=_cmd_list)
    p = sub.add_parser("info", help="print a task's spaces, stages and docstring")
    p.add_argument("id", help="task id or name, e.g. StageGym/PickPlace-v0 or PickPlace")
    p.add_argument("--spaces", action=argparse.BooleanOptionalAction, default=True,
                   help="make the env and print its observation and action spaces "
                   "(default; --no-spaces skips making it)")  # fmt: skip
    p.add_argument("--width", type=int, default=None, help="console width")
    p.set_defaults(func=_cmd_info)
    for module in _SUBCOMMAND_MODULES:
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name is None or not module.startswith(exc.name):  # a real import error
                raise
            continue
        mod.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except UnknownTaskError as exc:  # a typo in a task id: one line with the suggestions
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except ExtraNotInstalledError as exc:  # torch, a simulator ...: the extra to install
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # e.g. `stagegym list | head`: the reader has all it wanted
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
