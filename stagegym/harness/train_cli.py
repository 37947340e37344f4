"""``stagegym train METHOD --task T [flags]``: one run of any method the harness knows.

Each method of the registry (:mod:`stagegym.harness.methods`: ``demo3``, ``tdmpc2``,
``modem``, ``sac``, ``ppo``, ``sac+reward``, ``ppo+reward``, ``sac+demos`` and any
registered one) is a trainer module and the flags that make the method out of it
(``demo3_agent.train --mode tdmpc2``, ``stagegym.baselines.train --algo sac ...``).
``stagegym train`` runs that trainer with the method's flags first and the given ones after
them, unchanged (so a given flag wins, as in a sweep's ``extra_args``): in this process
through the module's ``main(argv)``, or, for a registered module without one, as the
harness does, ``python -m <module> ...`` in a subprocess. ``stagegym train --help`` lists the
methods, ``stagegym train METHOD --help`` the method's own flags; an unknown method is one
line naming the close ones (exit status 2).

Example:
    >>> trainer_argv(get_method("sac"), ["--task", "ToyPickPlace", "--steps", "200"])
    ['--algo', 'sac', '--learned-reward', 'false', '--task', 'ToyPickPlace', '--steps', '200']
    >>> shlex.join(trainer_command(get_method("tdmpc2"), ["--obs", "state"])[1:])
    '-m demo3_agent.train --mode tdmpc2 --obs state'
"""

from __future__ import annotations

import argparse
import importlib
import shlex
import subprocess
import sys
from collections.abc import Sequence

from stagegym.errors import UnknownMethodError
from stagegym.harness.methods import METHODS, Method, get_method

__all__ = ["add_parser", "run_method", "trainer_argv", "trainer_command"]


def trainer_argv(method: Method, flags: Sequence[str]) -> list[str]:
    """The trainer's arguments for ``method``: its fixed flags, then ``flags``."""
    return [*method.fixed_args, *flags]


def trainer_command(method: Method, flags: Sequence[str]) -> list[str]:
    """The subprocess form: ``[python, -m, module, *trainer_argv(...)]``."""
    return [sys.executable, "-m", method.module, *trainer_argv(method, flags)]


def run_method(name: str, flags: Sequence[str]) -> int:
    """Train one run of the method ``name`` with ``flags``; the trainer's exit status (2,
    with the message, when its module cannot be imported, e.g. an extra not installed).

    Raises :class:`~stagegym.errors.UnknownMethodError` for an unknown name. A trainer that
    exits through ``argparse`` (``--help``, a bad flag) raises ``SystemExit`` as it would on
    its own."""
    method = get_method(name)
    if "-h" in flags or "--help" in flags:
        print(f"stagegym train {method.name}: {method.description}")
        print(f"runs {shlex.join(['python', *trainer_command(method, [])[1:]])} [FLAGS]")
        print("(the method's flags are set; a flag given again wins); the trainer's flags:\n")
    try:
        trainer = importlib.import_module(method.module)
    except ImportError as exc:  # e.g. an extra missing: the message names it
        print(f"error: stagegym train {method.name}: {exc}", file=sys.stderr)
        return 2
    main = getattr(trainer, "main", None)
    if callable(main):
        from stagegym.training import invoked_as

        # a stopped run's resume hint repeats this command, not the trainer's arguments
        with invoked_as(["stagegym", "train", method.name, *flags]):
            return int(main(trainer_argv(method, flags)) or 0)
    return subprocess.run(trainer_command(method, flags)).returncode


def _methods_epilog() -> str:
    width = max(len(name) for name in METHODS)
    lines = [f"  {name:<{width}}  {m.description}" for name, m in METHODS.items()]
    return (
        "methods (the harness's registry, `stagegym harness methods` shows the commands):\n"
        + "\n".join(lines)
        + "\n\nexamples:\n"
        "  stagegym train demo3 --task ToyPickPlace --preset smoke --steps 300\n"
        "  stagegym train sac --task ToyPickPlace --obs state --steps 5000\n"
        "  stagegym train ppo --help      # the method's own flags"
    )


def _cmd_train(args: argparse.Namespace) -> int:
    try:
        return run_method(args.method, args.flags)
    except UnknownMethodError as exc:  # a typo in a method name: one line with suggestions
        print(f"error: {exc}", file=sys.stderr)
        return 2


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Attach ``train`` to the ``stagegym`` command."""
    p = subparsers.add_parser(
        "train",
        help="train one run of a method (demo3, tdmpc2, modem, sac, ppo, ...)",
        description="Train one run of a registered method; the flags after METHOD go to "
        "its trainer unchanged.",
        epilog=_methods_epilog(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("method", metavar="METHOD", help="a method of the list below")
    p.add_argument("flags", nargs=argparse.REMAINDER, metavar="FLAGS ...",
                   help="the trainer's flags, e.g. --task ToyPickPlace --steps 5000 "
                   "(stagegym train METHOD --help lists them)")  # fmt: skip
    p.set_defaults(func=_cmd_train)
