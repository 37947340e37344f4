"""``stagegym harness``: run benchmark sweeps and report them.

``stagegym harness run --spec sweep.yaml`` (or flags) trains methods x tasks x seeds,
``stagegym harness report SWEEP_DIR`` writes the tables and curves, ``stagegym harness
rename --spec sweep.yaml OLD_RUN=METHOD ...`` relabels runs after a default changed and
``stagegym harness methods`` lists the methods and the command each one runs.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["add_parser", "spec_from_args"]


def _extra(text: str) -> tuple[str, str]:
    method, sep, flags = text.partition("=")
    if not sep or not method:
        raise argparse.ArgumentTypeError(
            f"expected METHOD=FLAGS (e.g. demo3='--obs state'), got {text!r}"
        )
    return method, flags


def spec_from_args(args: argparse.Namespace):
    """The :class:`~stagegym.harness.spec.SweepSpec` of ``harness run``'s flags (over
    ``--spec`` when given)."""
    from stagegym.errors import SpecError
    from stagegym.harness.spec import SweepSpec

    extra = dict(args.extra or [])
    flags: dict[str, Any] = {
        "methods": args.methods,
        "tasks": args.tasks,
        "seeds": args.seeds,
        "steps": args.steps,
        "eval_every": args.eval_every,
        "eval_episodes": args.eval_episodes,
        "jobs": args.jobs,
        "sweep_dir": args.sweep_dir,
    }
    if args.spec:
        spec = SweepSpec.from_file(args.spec, **flags)
        if extra:  # a method's flags from the command line replace that method's in the file
            spec.extra_args = {**spec.extra_args, **SweepSpec(extra_args=extra).extra_args}
        return spec
    if not (args.methods and args.tasks):
        raise SpecError("harness run needs --spec FILE, or at least --methods and --tasks")
    chosen = {k: v for k, v in flags.items() if v is not None}
    return SweepSpec.from_dict({**chosen, "extra_args": extra}, source="command line")


def _cmd_run(args: argparse.Namespace) -> int:
    from stagegym.harness.report import write_report
    from stagegym.harness.runner import run_sweep

    spec = spec_from_args(args)
    outcomes = run_sweep(
        spec,
        backend=args.backend,
        address=args.address,
        cpus_per_run=args.cpus_per_run,
        dry_run=args.dry_run,
        progress=not args.no_progress,
    )
    if args.dry_run:
        return 0
    counts = {s: sum(o.status == s for o in outcomes) for s in ("done", "skipped", "failed")}
    print(f"{len(outcomes)} runs in {spec.sweep_dir}: {counts['done']} trained, "
          f"{counts['skipped']} skipped (already complete), {counts['failed']} failed")  # fmt: skip
    for outcome in outcomes:
        if outcome.status == "failed":
            print(f"  failed: {outcome.run.name} (exit code {outcome.returncode}), log: "
                  f"{outcome.run.path / 'log.txt'}")  # fmt: skip
    if args.report:
        write_report(spec.sweep_dir)
    return 1 if counts["failed"] else 0


def _cmd_report(args: argparse.Namespace) -> int:
    from stagegym.harness.report import write_report

    write_report(args.sweep_dir, plots=not args.no_plots, n_resamples=args.resamples,
                 width=args.width)  # fmt: skip
    plots = "" if args.no_plots else " and success_<Task>.png"
    print(f"wrote summary.csv, summary.md{plots} in {args.sweep_dir}")
    return 0


def _move(text: str) -> tuple[str, str]:
    old, sep, method = text.partition("=")
    if not sep or not old or not method:
        raise argparse.ArgumentTypeError(
            f"expected OLD_RUN=METHOD (e.g. ToyPickPlace-demo3-s1=demo3@wide), got {text!r}"
        )
    return old, method


def _cmd_rename(args: argparse.Namespace) -> int:
    from stagegym.harness.rename import rename_runs
    from stagegym.harness.spec import SweepSpec

    spec = SweepSpec.from_file(args.spec, sweep_dir=args.sweep_dir)
    rename_runs(spec, dict(args.moves), echo=print)
    return 0


def _cmd_restore(args: argparse.Namespace) -> int:
    from stagegym.harness.restore import restore_runs
    from stagegym.harness.spec import SweepSpec

    spec = SweepSpec.from_file(args.spec, sweep_dir=args.sweep_dir)
    done = restore_runs(spec, args.curves, skip=args.skip, echo=print)
    print(f"restored {len(done)} run(s) into {Path(spec.sweep_dir) / 'archive'}")
    return 0


def _cmd_methods(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from stagegym.harness.methods import METHODS

    placeholders: dict[str, Any] = {"task": "TASK", "seed": "SEED", "steps": "STEPS",
                                    "run_dir": "SWEEP/runs", "run_name": "NAME",
                                    "eval_every": "K", "eval_episodes": "E"}  # fmt: skip
    table = Table(title="harness methods")
    for column in ("method", "family", "description", "command"):
        table.add_column(column)
    for method in METHODS.values():
        command = method.command(**placeholders)
        text = shlex.join(["python", *command[1:]])
        table.add_row(method.name, method.family, method.description, text + " [--resume]")
    Console(width=args.width).print(table)
    return 0


def _guard(func: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    """Errors that name a bad spec, a missing folder or Ray print one line, exit code 2."""

    def run(args: argparse.Namespace) -> int:
        from stagegym.errors import HarnessError, ResultsError, SpecError
        from stagegym.harness.runner import SweepInterrupted

        try:
            return func(args)
        except SweepInterrupted as exc:
            print(f"stagegym harness: {exc}", file=sys.stderr)
            return 130
        except (SpecError, HarnessError, ResultsError, FileNotFoundError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2

    return run


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    harness = subparsers.add_parser("harness", help="benchmark sweeps: run, report, methods")
    sub = harness.add_subparsers(dest="harness_command", required=True)

    p = sub.add_parser("run", help="train methods x tasks x seeds (skips complete runs)")
    p.add_argument("--spec", default=None, help="YAML or JSON sweep spec (flags override it)")
    p.add_argument("--methods", default=None, help="comma-separated, e.g. demo3,tdmpc2,sac")
    p.add_argument("--tasks", default=None, help="names/ids, 'all', a backend (metaworld) or a tag")
    p.add_argument("--seeds", default=None, help="e.g. 1,2,3 or 1-5")
    p.add_argument("--steps", default=None, help="interactions per run, or 'paper'")
    p.add_argument("--eval-every", type=int, default=None)
    p.add_argument("--eval-episodes", type=int, default=None)
    p.add_argument("--extra", type=_extra, action="append", metavar="METHOD=FLAGS",
                   help="extra flags for one method's command (repeatable)")  # fmt: skip
    p.add_argument("--jobs", type=int, default=None, help="runs at once (local backend)")
    p.add_argument("--sweep-dir", default=None, help="where runs and the report go")
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument(
        "--address", default=None, help="Ray cluster: auto, HOST:PORT (default: a new local Ray)"
    )
    p.add_argument("--cpus-per-run", type=float, default=1.0, help="Ray CPUs per run")
    p.add_argument("--dry-run", action="store_true", help="print the commands, run nothing")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.add_argument("--report", action="store_true", help="write the report afterwards")
    p.set_defaults(func=_guard(_cmd_run))

    p = sub.add_parser("report", help="summary.csv, summary.md and success curves of a sweep")
    p.add_argument("sweep_dir", help="the sweep folder (holds runs/)")
    p.add_argument("--resamples", type=int, default=10_000, help="bootstrap resamples")
    p.add_argument("--no-plots", action="store_true", help="skip the png curves")
    p.add_argument("--width", type=int, default=None, help="console width")
    p.set_defaults(func=_guard(_cmd_report))

    p = sub.add_parser(
        "rename", help="give runs new method labels after a default changed (resumable there)"
    )
    p.add_argument("moves", nargs="+", type=_move, metavar="OLD_RUN=METHOD",
                   help="a run folder's name under SWEEP/runs and its new method")  # fmt: skip
    p.add_argument("--spec", required=True, help="the changed sweep spec (plans the new names)")
    p.add_argument("--sweep-dir", default=None, help="the sweep folder (default: the spec's)")
    p.set_defaults(func=_guard(_cmd_rename))

    p = sub.add_parser(
        "restore", help="archive a results page's committed curves into a sweep, for its report"
    )
    p.add_argument("curves", help="the page's curves/ folder (<run>.json or <run>/results.json)")
    p.add_argument("--spec", required=True, help="the sweep spec that planned the runs")
    p.add_argument("--sweep-dir", default=None, help="the sweep folder (default: the spec's)")
    p.add_argument("--skip", nargs="*", default=[], metavar="RUN", help="run names to leave out")
    p.set_defaults(func=_guard(_cmd_restore))

    p = sub.add_parser("methods", help="list the methods and the command each runs")
    p.add_argument("--width", type=int, default=None, help="console width")
    p.set_defaults(func=_cmd_methods)
