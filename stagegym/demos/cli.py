"""``stagegym demos ...``: inspect, render, video, generate, ship, import-maniskill, export-minari,
export-robomimic, export-lerobot.

Each command is a thin layer over the library functions of :mod:`stagegym.demos`; errors of
the :class:`~stagegym.demos.format.DemoError` family, and a full disk (``No space left on
device``, naming the file), print as one line and exit with 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

from stagegym.core import OBS_MODES

__all__ = ["add_parser"]


def _cmd_inspect(args: argparse.Namespace) -> int:
    from stagegym.demos.loading import load

    ds = load(args.file, render=False)
    out = Console(width=args.width)
    lengths = ds.lengths
    summary = Table(title=str(ds.path), show_header=False)
    summary.add_column("field", style="bold")
    summary.add_column("value")
    rows = [
        ("env", f"{ds.env_id}  kwargs={ds.env_kwargs}"),
        ("source", ds.source),
        ("created", f"{ds.created} (format_version {ds.format_version})"),
        ("episodes", str(len(ds))),
        ("steps", _length_summary(ds.total_steps, lengths)),
        ("success", f"{int(ds.successes.sum())}/{len(ds)}"),
        ("max stage", "  ".join(f"{k}: {v}" for k, v in ds.stage_histogram().items())),
        ("states", "yes" if ds.has_states else "no"),
        (
            "observations",
            "stored"
            if ds.has_observations
            else "not stored (compact: rendered from states on load)",
        ),
        ("size", f"{ds.path.stat().st_size / 1e6:.2f} MB"),
    ]
    for key, space in ds.observation_space.spaces.items():
        rows.append((f"obs/{key}", f"{space.shape} {space.dtype}"))
    rows.append(("actions", f"{ds.action_space.shape} {ds.action_space.dtype}"))
    for field, value in rows:
        summary.add_row(field, value)
    out.print(summary)
    if args.episodes:
        table = Table(title="episodes")
        for column in ("demo", "seed", "T", "success", "max stage", "return"):
            table.add_column(column, justify="right")
        for episode in ds:
            table.add_row(
                str(episode.index),
                str(episode.seed),
                str(episode.num_samples),
                "yes" if episode.success else "no",
                str(episode.max_stage),
                f"{float(episode.rewards.sum()):.1f}",
            )
        out.print(table)
    return 0


def _length_summary(total: int, lengths: Any) -> str:
    if not len(lengths):
        return "0"
    return f"{total} (length min {lengths.min()}, mean {lengths.mean():.1f}, max {lengths.max()})"


def _default_render_out(path: Path, args: argparse.Namespace) -> Path:
    """In the current folder, not beside ``path`` (a shipped file lies in site-packages)."""
    parts = [path.stem]
    if args.image_size:
        parts.append(f"{args.image_size}px")
    if args.cameras:
        parts.append("+".join(args.cameras))
    if args.obs_mode:
        parts.append(args.obs_mode.replace("+", "-"))
    return Path.cwd() / ("-".join(parts) + ".hdf5")


def _cmd_render(args: argparse.Namespace) -> int:
    from stagegym.demos.replay import render_file

    overrides: dict[str, Any] = {}
    if args.image_size:
        overrides["image_size"] = args.image_size
    if args.cameras:
        overrides["cameras"] = args.cameras
    if args.obs_mode:
        overrides["obs_mode"] = args.obs_mode
    src = Path(args.file)
    out = Path(args.out) if args.out else _default_render_out(src, args)
    if out.resolve() == src.resolve():
        raise SystemExit("stagegym demos render: --out must differ from the source file")
    path = render_file(src, out, overrides, progress=not args.quiet)
    print(f"wrote {path}")
    return 0


def _cmd_video(args: argparse.Namespace) -> int:
    from stagegym.demos.video import write_video

    path = write_video(
        args.file, args.out, episodes=args.episodes, fps=args.fps, image_size=args.image_size
    )
    print(f"wrote {path}")
    return 0


def _cmd_generate(args: argparse.Namespace) -> int:
    from stagegym.demos.generate import evaluate_expert, generate

    ids = _task_ids(args.ids)
    if args.out and len(ids) != 1:
        raise SystemExit("stagegym demos generate: --out needs exactly one task id")
    results = []
    for task in ids:
        if args.report:
            results.append(evaluate_expert(task, args.n, seed=args.seed, progress=not args.quiet))
        else:
            results.append(
                generate(
                    task,
                    args.n,
                    out=args.out,
                    seed=args.seed,
                    successful_only=not args.all_episodes,
                    images=args.images,
                    compact=args.compact,
                    mode="a" if args.append else "w",
                    progress=not args.quiet,
                )
            )
            print(f"wrote {Path(results[-1].path).resolve()}")
    _print_results(results, title="expert success" if args.report else "generated demos")
    return 0


def _task_ids(ids: list[str]) -> list[str]:
    from stagegym.specs import get_spec

    if ids == ["all"]:
        from stagegym.experts import expert_ids

        return expert_ids()
    return [get_spec(i).id for i in ids]


def _print_results(results: list[Any], title: str) -> None:
    from stagegym.specs import get_spec

    table = Table(title=title)
    for column in ("task", "expert", "episodes", "success", "rate", "mean T", "s/episode"):
        table.add_column(column, justify="right")
    for r in results:
        table.add_row(
            get_spec(r.task).name,
            r.expert,
            str(r.attempts),
            str(r.successes),
            f"{100 * r.success_rate:.0f} %",
            f"{sum(r.lengths) / max(len(r.lengths), 1):.0f}",
            f"{r.seconds_per_episode:.2f}",
        )
    _print_table(table)


def _print_table(table: Table) -> None:
    # a pipe or log file gets the full table, not 80 columns of ellipses
    Console(width=None if sys.stdout.isatty() else 120).print(table)


def _cmd_ship(args: argparse.Namespace) -> int:
    from stagegym.demos.generate import ship

    tasks = _task_ids(["all"]) if args.all else (_task_ids(args.ids) if args.ids else None)
    results = ship(tasks, seed=args.seed, progress=not args.quiet)
    _print_results(results, title="shipped demos")
    return 0


def _cmd_verify(args: argparse.Namespace) -> int:
    from stagegym.demos.generate import verify_shipped
    from stagegym.demos.manifest import read_manifest
    from stagegym.specs import get_spec

    tasks = _task_ids(args.ids) if args.ids else list(read_manifest()["datasets"])
    table = Table(title="shipped demos: load, validate, replay")
    columns = ("task", "episodes", "required", "successful", "replay reproduces", "open loop",
               "stage +-1", "s", "ok")  # fmt: skip
    for column in columns:
        table.add_column(column, justify="right")
    failed = 0
    for task in tasks:
        r = verify_shipped(task, args.episodes, progress=not args.quiet)
        failed += not r.ok
        table.add_row(
            get_spec(r.task).name,
            str(r.episodes),
            str(r.required),
            str(r.successful),
            f"{r.reproduced}/{r.replayed}",
            f"{r.open_loop}/{r.replayed}",
            f"{r.shifted}/{r.replayed}",
            f"{r.seconds:.0f}",
            "yes" if r.ok else "NO",
        )
    _print_table(table)
    return 1 if failed else 0


def _cmd_import_maniskill(args: argparse.Namespace) -> int:
    from stagegym.demos.interop import import_maniskill

    path = import_maniskill(args.traj, args.out, json_path=args.json, progress=not args.quiet)
    print(f"wrote {path}")
    return 0


def _cmd_export_minari(args: argparse.Namespace) -> int:
    from stagegym.demos.interop import export_minari

    metadata = _options(args, "description", "author", "author_email", "code_permalink")
    dataset = export_minari(args.file, args.dataset_id, progress=not args.quiet, **metadata)
    print(f"wrote Minari dataset {args.dataset_id!r} with {dataset.total_episodes} episodes")
    return 0


def _cmd_export_robomimic(args: argparse.Namespace) -> int:
    from stagegym.demos.interop import export_robomimic

    options = _options(args, "cameras", "image_size", "obs_mode", "valid_fraction")
    path = export_robomimic(args.file, args.out, progress=not args.quiet, **options)
    print(f"wrote robomimic dataset {path}")
    return 0


def _cmd_export_lerobot(args: argparse.Namespace) -> int:
    from stagegym.demos.lerobot import export_lerobot

    out = args.out or f"{_stem(args.file)}-lerobot"
    options = _options(args, "obs_mode", "cameras", "image_size", "fps", "task", "robot_type")
    path = export_lerobot(
        args.file, out, codebase_version=args.codebase_version, progress=not args.quiet, **options
    )
    print(f"wrote LeRobot dataset ({args.codebase_version}) {path}")
    return 0


def _stem(source: str) -> str:
    """A demo file's stem, or a task's name."""
    from stagegym.specs import get_spec

    return Path(source).stem if Path(source).exists() else get_spec(source).name


def _fraction(text: str) -> float:
    """An argparse type: a number in ``[0, 1)``."""
    value = float(text)
    if not 0.0 <= value < 1.0:
        raise argparse.ArgumentTypeError(f"must be in [0, 1), got {text}")
    return value


def _fps(text: str) -> int:
    """An argparse type: frames per second, a whole number of 1 or more."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(
            f"frames per second must be a whole number of 1 or more, got {text!r}"
        )
    return value


def _options(args: argparse.Namespace, *names: str) -> dict[str, Any]:
    """The flags ``names`` of ``args`` as keyword arguments of the same names."""
    return {name: getattr(args, name) for name in names}


def add_parser(subparsers: Any) -> None:
    """Add the ``demos`` command group to the ``stagegym`` CLI."""
    demos = subparsers.add_parser("demos", help="inspect, render, generate and convert demos")
    sub = demos.add_subparsers(dest="demos_command", required=True)

    p = sub.add_parser("inspect", help="episodes, lengths, success, stage histogram")
    p.add_argument("file", help="demo file, or a task id for its shipped demos")
    p.add_argument("--episodes", action="store_true", help="also list every episode")
    p.add_argument("--width", type=int, default=None, help="console width")
    p.set_defaults(func=_guard(_cmd_inspect))

    p = sub.add_parser("render", help="re-render observations at another image size/cameras")
    p.add_argument("file")
    p.add_argument("--image-size", type=int, default=None)
    p.add_argument("--cameras", nargs="+", default=None)
    p.add_argument(
        "--obs-mode",
        choices=OBS_MODES,
        default=None,
        help="'state': proprio + state, no cameras; 'rgb+state': cameras too",
    )
    p.add_argument(
        "--out",
        default=None,
        help="default: FILE's name + -<size>px[-cams][-obs mode].hdf5 in the current folder",
    )
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_guard(_cmd_render))

    p = sub.add_parser("video", help="write an mp4 of episodes (cameras + stage bar)")
    p.add_argument("file", help="demo file or task id")
    p.add_argument("out", help="output .mp4")
    p.add_argument("--episodes", type=int, nargs="+", default=None, help="default: first 3")
    p.add_argument("--fps", type=_fps, default=10, help="frames per second (default 10)")
    p.add_argument("--image-size", type=int, default=None)
    p.set_defaults(func=_guard(_cmd_video))

    p = sub.add_parser("generate", help="record demos from a task's scripted expert")
    p.add_argument("ids", nargs="+", help="task ids or names, or 'all'")
    p.add_argument("-n", type=int, required=True, help="episodes (successful ones by default)")
    p.add_argument("--out", default=None, help="default: <Name>.hdf5 in the current folder")
    p.add_argument("--seed", type=int, default=0, help="episode k uses seed + k")
    p.add_argument(
        "--report",
        action="store_true",
        help="only run the expert for n episodes and print its success rate",
    )
    p.add_argument("--all-episodes", action="store_true", help="keep failed episodes too")
    p.add_argument("--images", action="store_true", help="record camera images too")
    p.add_argument(
        "--compact",
        action="store_true",
        help="record no observations (states only, rendered on load)",
    )
    p.add_argument("--append", action="store_true", help="append to --out instead of replacing")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_guard(_cmd_generate))

    p = sub.add_parser(
        "ship", help="regenerate the shipped demos in stagegym/datasets/ and the manifest"
    )
    p.add_argument("ids", nargs="*", help="tasks (default: every task in the manifest)")
    p.add_argument("--all", action="store_true", help="every task that has an expert")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_guard(_cmd_ship))

    p = sub.add_parser(
        "verify", help="check shipped demos: count, success, validate, replay reproduces"
    )
    p.add_argument("ids", nargs="*", help="tasks (default: every task in the manifest)")
    p.add_argument(
        "--episodes", type=int, default=None, help="replay only the first K episodes of each"
    )
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_guard(_cmd_verify))

    p = sub.add_parser("import-maniskill", help="convert a ManiSkill trajectory .h5 (+ .json)")
    p.add_argument("traj", help="ManiSkill trajectory .h5")
    p.add_argument("out", help="output demo file")
    p.add_argument("--json", default=None, help="default: the .json beside the .h5")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_guard(_cmd_import_maniskill))

    p = sub.add_parser("export-minari", help="write a local Minari dataset (needs minari)")
    p.add_argument("file", help="demo file or task id")
    p.add_argument("dataset_id", help="e.g. stagegym/ToyPickPlace/expert-v0")
    p.add_argument("--author", default=None, help="default: StageGym")
    p.add_argument("--author-email", default=None)
    p.add_argument("--code-permalink", default=None)
    p.add_argument(
        "--description", default=None, help="default: the task, source and recording time"
    )
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_guard(_cmd_export_minari))

    p = sub.add_parser(
        "export-robomimic", help="write a file robomimic's SequenceDataset reads (obs/next_obs)"
    )
    p.add_argument("file", help="demo file or task id")
    p.add_argument("out", help="output .hdf5")
    p.add_argument("--cameras", nargs="+", default=None, help="default: the recorded ones")
    p.add_argument("--image-size", type=int, default=None, help="default: the recorded one")
    p.add_argument(
        "--obs-mode",
        choices=OBS_MODES,
        default=None,
        help="observations written: 'rgb' cameras + proprio, 'state' proprio + state (nothing "
        "rendered), 'rgb+state' all (default: the recorded ones; 'rgb' for a compact file)",
    )
    p.add_argument(
        "--valid-fraction", type=_fraction, default=0.1, help="share of demos in mask/valid"
    )
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_guard(_cmd_export_robomimic))

    from stagegym.demos.lerobot import DEFAULT_FPS, LEROBOT_VERSIONS

    p = sub.add_parser(
        "export-lerobot",
        help="write a LeRobot dataset folder (parquet + mp4 + meta/; needs pyarrow, not lerobot)",
    )
    p.add_argument("file", help="demo file or task id")
    p.add_argument("--out", default=None, help="the folder (new or empty); default: <name>-lerobot")
    p.add_argument(
        "--obs-mode",
        choices=OBS_MODES,
        default=None,
        help="'rgb': camera videos + observation.state; 'state': observation.state and "
        "observation.environment_state, no videos; 'rgb+state': all (default: the recorded "
        "ones; 'rgb' for a compact file)",
    )
    p.add_argument("--cameras", nargs="+", default=None, help="default: the recorded ones")
    p.add_argument("--image-size", type=int, default=None, help="default: the recorded one")
    p.add_argument("--fps", type=_fps, default=DEFAULT_FPS, help="frames per second (one per step)")
    p.add_argument(
        "--codebase-version",
        choices=LEROBOT_VERSIONS,
        default=LEROBOT_VERSIONS[0],
        help="LeRobot's layout: v3.0 (lerobot >= 0.4) or v2.1 (lerobot 0.3)",
    )
    p.add_argument(
        "--task", default=None, help="the task text; default: its docstring's first line"
    )
    p.add_argument("--robot-type", default=None, help="info.json's robot_type (default: null)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_guard(_cmd_export_lerobot))


def _guard(func: Any) -> Any:
    def run(args: argparse.Namespace) -> int:
        from stagegym.atomic import disk_full_message
        from stagegym.errors import DemoError, UnknownTaskError

        try:
            return func(args)
        except (
            DemoError,
            UnknownTaskError,
            IsADirectoryError,
            NotADirectoryError,
            FileExistsError,
        ) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        except OSError as exc:
            message = disk_full_message(exc)
            if message is None:
                raise
            print(f"error: {message}", file=sys.stderr)
            return 2

    return run
