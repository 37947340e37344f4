"""The ``stagegym`` command line.

``stagegym list`` prints the task table, ``stagegym info <id>`` one task's spaces, stages and
docstring, ``stagegym train METHOD`` one run of a method (``demo3``, ``sac``, ...). Other
commands (``demos``, ``reward``, ``harness``, ``train``) live beside the code they drive and
are attached here.
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import os
import sys
from collections.abc import Sequence

from rich.console import Console
from rich.table import Table

from stagegym.specs import TASKS, UnknownTaskError, get_spec

__all__ = ["main"]

#: modules that add a subcommand: each defines ``add_parser(subparsers)``
_SUBCOMMAND_MODULES = (
    "stagegym.rollout",
    "stagegym.demos.cli",
    "stagegym.reward.cli",
    "stagegym.harness.cli",
    "stagegym.harness.train_cli",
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


def _cmd_info(args: argparse.Namespace) -> int:
    spec = get_spec(args.id)
    module_name, class_name = spec.entry_point.split(":")
    cls = getattr(importlib.import_module(module_name), class_name)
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

        env = gym.make(spec.id)
        out.print(f"observation_space: {env.observation_space}")
        out.print(f"action_space: {env.action_space}")
        env.close()
    out.print(inspect.cleandoc(cls.__doc__ or ""), markup=False, highlight=False)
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
    p.add_argument("--spaces", action="store_true", help="make the env and print its spaces")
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
    except BrokenPipeError:  # e.g. `stagegym list | head`: the reader has all it wanted
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
