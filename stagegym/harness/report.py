"""Aggregate a sweep's ``results.json`` files into tables and curves.

For each (method, task) and each evaluation step: the success rate as a mean over seeds with
a 95 % confidence interval (:func:`stagegym.harness.stats.success_ci`: a percentile bootstrap
over seeds with >= 2 seeds, a Wilson interval over the one seed's episodes otherwise; the
``ci_method`` column says which), the mean highest stage and return, the mean hours per 100k
interactions (each learner's own figure; DEMO3's covers the last process of a resumed run)
and how many seeds are complete.

Seeds of one (method, task) can hold different evaluation steps (a run still going, a
changed ``eval_every``): the curve is drawn only at the steps every seed with at least one
evaluation shares, and the ``final`` row is the last of them, so each point averages the
same seeds.

Writes ``summary.csv`` (every step), ``summary.md`` (the final rows, then every seed's
success and highest-stage curves beside its BC policy's) and
``success_<Task>.png`` (success vs interactions, one line per method, shaded CI) into the
sweep folder.

Example:
    >>> import tempfile
    >>> from stagegym.evaluation import write_results
    >>> sweep = tempfile.mkdtemp()
    >>> for seed, rate in [(1, 0.2), (2, 0.6)]:
    ...     _ = write_results(f"{sweep}/runs/s{seed}", {"task": "StageGym/ToyPickPlace-v0",
    ...         "method": "sac", "seed": seed, "steps": 100, "budget": 100, "complete": True,
    ...         "hours_per_100k": 1.0, "curve": [{"step": 100, "success_rate": rate,
    ...         "max_stage": 1.0, "return": 50.0, "successes": [1, 0, 0, 0, 0]}]})
    >>> row = summarize(sweep).final_rows[0]
    >>> row.method, row.seeds, round(row.success_mean, 2), row.ci_method
    ('sac', 2, 0.4, 'bootstrap over seeds')
"""

from __future__ import annotations

import csv
import io
import json
import math
import sys
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from stagegym.atomic import atomic_path, write_text
from stagegym.errors import ResultsError, UnknownTaskError
from stagegym.evaluation import RESULTS_FILE, interaction_limits, read_results
from stagegym.extras import require
from stagegym.harness.methods import METHODS
from stagegym.harness.runner import RUN_FILE, SWEEP_FILE
from stagegym.harness.stats import success_ci
from stagegym.specs import TASKS, get_spec

__all__ = [
    "Summary",
    "SummaryRow",
    "above_bc_from",
    "collect_results",
    "print_table",
    "summarize",
    "write_report",
]


@dataclass
class SummaryRow:
    """One (method, task, evaluation step) of a sweep."""

    method: str
    """Method name."""
    task: str
    """Task name (``ToyPickPlace``)."""
    step: int | None
    """Interactions at this evaluation (None: no evaluation shared by the seeds yet)."""
    final: bool
    """The last step every seed shares: the row the tables show."""
    seeds: int
    """Seeds averaged at this step."""
    seeds_complete: int
    """Seeds whose run reached its budget."""
    seeds_total: int
    """Seeds planned (from ``sweep.json``; else the seeds found)."""
    success_mean: float
    """Mean success rate over seeds."""
    ci_low: float
    """Lower end of the 95 % interval."""
    ci_high: float
    """Upper end of the 95 % interval."""
    ci_method: str
    """``bootstrap over seeds``, ``Wilson over episodes`` or ``none``."""
    max_stage_mean: float
    """Mean over seeds of the mean highest stage reached."""
    return_mean: float
    """Mean over seeds of the mean episode return."""
    hours_per_100k: float
    """Mean over seeds of wall-clock hours per 100k interactions."""
    prior_mean: float = math.nan
    """Mean over seeds of the policy prior's success rate at this step (the model-based
    methods evaluate their prior beside the planner: ``pi_success_rate``; nan otherwise)."""
    bc_mean: float = math.nan
    """Mean over seeds of the phase-1 BC policy's success rate (``bc_eval`` of a method that
    pretrains by BC, the same at every step; nan otherwise)."""


@dataclass
class Summary:
    """Every row of a sweep's report, plus what the aggregation had to note."""

    rows: list[SummaryRow] = field(default_factory=list)
    """One row per (method, task, shared step); rows without a step have ``step=None``."""
    notes: list[str] = field(default_factory=list)
    """Duplicates, unreadable files, seeds without a shared step."""
    runs: dict[tuple[str, str], dict[int, dict[str, Any]]] = field(default_factory=dict)
    """``{(method, task name): {seed: results}}``: the per-seed curves behind the rows."""

    @property
    def final_rows(self) -> list[SummaryRow]:
        return [row for row in self.rows if row.final]


def _task_name(task: str) -> str:
    try:
        return get_spec(task).name
    except UnknownTaskError:
        return task.split("/")[-1].removesuffix("-v0")


def _method_of(path: Path, results: dict[str, Any]) -> str:
    # the harness's name wins: learners may record a coarser one (DEMO3 writes its mode)
    try:
        return str(json.loads((path.parent / RUN_FILE).read_text())["method"])
    except (OSError, ValueError, KeyError):
        return str(results["method"])


def collect_results(
    sweep_dir: str | Path,
) -> tuple[dict[tuple[str, str], dict[int, dict[str, Any]]], list[str]]:
    """``{(method, task name): {seed: results}}`` for every results.json under ``sweep_dir``,
    and notes on the files it skipped."""
    groups: dict[tuple[str, str], dict[int, dict[str, Any]]] = {}
    where: dict[tuple[str, str, int], Path] = {}
    notes = []
    for path in sorted(Path(sweep_dir).rglob(RESULTS_FILE)):
        try:
            results = read_results(path)
        except ResultsError as exc:
            notes.append(f"skipped {exc}")
            continue
        key = (_method_of(path, results), _task_name(str(results["task"])))
        seed = int(results["seed"])
        if seed in groups.get(key, {}):
            notes.append(f"{path}: seed {seed} of {key[0]} on {key[1]} is also in "
                         f"{where[(*key, seed)]}; kept the first")  # fmt: skip
            continue
        groups.setdefault(key, {})[seed] = results
        where[(*key, seed)] = path
    return groups, notes


def _planned(sweep_dir: Path) -> dict[tuple[str, str], int]:
    """(method, task name) -> planned seed count, from ``sweep.json`` when it is readable."""
    from stagegym.errors import SpecError
    from stagegym.harness.spec import parse_seeds, resolve_tasks

    try:
        sweep = json.loads((sweep_dir / SWEEP_FILE).read_text())
        tasks = resolve_tasks(sweep["tasks"])
        seeds = len(parse_seeds(sweep["seeds"]))
        return {(m, t.name): seeds for m in sweep["methods"] for t in tasks}
    except (OSError, ValueError, KeyError, TypeError, SpecError):
        return {}


def _mean(values: Iterable[Any]) -> float:
    finite = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    return float(np.mean(finite)) if finite else float("nan")


def _bc_point(results: dict[str, Any]) -> dict[str, Any] | None:
    """The phase-1 BC policy's evaluation of a run, if it has one."""
    bc = results.get("bc_eval")
    return bc if isinstance(bc, dict) else None


def _bc_success(results: dict[str, Any]) -> float | None:
    return (_bc_point(results) or {}).get("success_rate")


def _order(key: tuple[str, str]) -> tuple[int, str, int, str]:
    method, task = key
    methods, tasks = list(METHODS), [s.name for s in TASKS.values()]
    base = method.partition("@")[0]  # a variant sorts after its base method
    return (methods.index(base) if base in methods else len(methods), method,
            tasks.index(task) if task in tasks else len(tasks), task)  # fmt: skip


def summarize(sweep_dir: str | Path, *, n_resamples: int = 10_000, seed: int = 0) -> Summary:
    """The report's rows for ``sweep_dir`` (nothing written)."""
    sweep_dir = Path(sweep_dir)
    groups, notes = collect_results(sweep_dir)
    planned = _planned(sweep_dir)
    summary = Summary(notes=notes, runs=groups)
    for key in sorted(set(groups) | set(planned), key=_order):
        method, task = key
        by_seed = groups.get(key, {})
        complete = sum(bool(r["complete"]) for r in by_seed.values())
        total = max(planned.get(key, 0), len(by_seed))
        hours = _mean(r.get("hours_per_100k") for r in by_seed.values())
        bc = _mean(_bc_success(r) for r in by_seed.values())
        curves = {s: {int(p["step"]): p for p in r["curve"]} for s, r in by_seed.items()}
        curves = {s: c for s, c in curves.items() if c}
        shared = sorted(set.intersection(*(set(c) for c in curves.values()))) if curves else []
        if curves and not shared:
            notes.append(f"{method} on {task}: seeds {sorted(curves)} share no evaluation step")
        common = {"method": method, "task": task, "seeds_complete": complete,
                  "seeds_total": total, "hours_per_100k": hours, "bc_mean": bc}  # fmt: skip
        if not shared:
            summary.rows.append(SummaryRow(step=None, final=True, seeds=0, success_mean=math.nan,
                                           ci_low=math.nan, ci_high=math.nan, ci_method="none",
                                           max_stage_mean=math.nan, return_mean=math.nan,
                                           **common))  # fmt: skip
            continue
        for step in shared:
            points = [curves[s][step] for s in sorted(curves)]
            mean, low, high, how = success_ci(
                [float(p["success_rate"]) for p in points],
                [p.get("successes") or [] for p in points],
                n_resamples=n_resamples,
                seed=seed,
            )
            summary.rows.append(
                SummaryRow(
                    step=step,
                    final=step == shared[-1],
                    seeds=len(points),
                    success_mean=mean,
                    ci_low=low,
                    ci_high=high,
                    ci_method=how,
                    max_stage_mean=_mean(p["max_stage"] for p in points),
                    return_mean=_mean(p["return"] for p in points),
                    prior_mean=_mean(p.get("pi_success_rate") for p in points),
                    **common,
                )
            )
    return summary


def _fmt(value: Any, digits: int = 3) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{value:.{digits}f}"
    return str(value)


def _csv(summary: Summary) -> str:
    buffer = io.StringIO()
    names = [f.name for f in fields(SummaryRow)]
    writer = csv.DictWriter(buffer, fieldnames=names, lineterminator="\n")
    writer.writeheader()
    for row in summary.rows:
        writer.writerow({k: ("" if v is None else _fmt(v, 4) if isinstance(v, float) else v)
                         for k, v in asdict(row).items()})  # fmt: skip
    return buffer.getvalue()


_COLUMNS = ("method", "task", "seeds done", "step", "success", "95 % CI", "CI", "max stage",
            "prior", "BC", "h / 100k")  # fmt: skip


def _cells(row: SummaryRow) -> list[str]:
    interval = "-" if math.isnan(row.ci_low) else f"[{row.ci_low:.2f}, {row.ci_high:.2f}]"
    how = "no evaluation yet" if row.step is None else row.ci_method
    cells = [row.method, row.task, f"{row.seeds_complete}/{row.seeds_total}", _fmt(row.step),
             _fmt(row.success_mean, 2), interval, how, _fmt(row.max_stage_mean, 2),
             _fmt(row.prior_mean, 2), _fmt(row.bc_mean, 2),
             _fmt(row.hours_per_100k, 2)]  # fmt: skip
    return ["-" if cell == "nan" else cell for cell in cells]


def above_bc_from(curve: list[dict[str, Any]], bc_success: float) -> int | None:
    """The first evaluation step from which every later evaluation's success is at least
    ``bc_success`` (None: the last one is below it).

    Example:
        >>> curve = [{"step": s, "success_rate": r} for s, r in [(1, .5), (2, .2), (3, .4)]]
        >>> above_bc_from(curve, 0.4), above_bc_from(curve, 0.5)
        (3, None)
    """
    first = None
    for point in sorted(curve, key=lambda p: int(p["step"])):
        if float(point["success_rate"]) >= bc_success:
            first = int(point["step"]) if first is None else first
        else:
            first = None
    return first


def _cell(point: dict[str, Any] | None, key: str) -> str:
    """``point[key]`` to one decimal, the prior's (``pi_<key>``) in brackets where logged."""
    if point is None or point.get(key) is None:
        return ""
    cell = f"{float(point[key]):.1f}"
    if point.get(f"pi_{key}") is not None:
        cell += f" ({float(point[f'pi_{key}']):.1f})"
    return cell


def _md_row(cells: list[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def _seed_tables(summary: Summary) -> list[str]:
    """Markdown: per task, every seed's curve twice: its success (the prior's in brackets),
    its BC policy's success and the step from which the planner stays at or above it; then
    its mean highest stage, where a hard task shows progress before any episode succeeds."""
    lines: list[str] = []
    for task in dict.fromkeys(task for _, task in summary.runs):
        keys = sorted((k for k in summary.runs if k[1] == task), key=_order)
        steps = sorted({int(p["step"]) for k in keys for r in summary.runs[k].values()
                        for p in r["curve"]})  # fmt: skip
        if not steps:
            continue
        step_head = [f"{s / 1000:g}k" if s >= 1000 else str(s) for s in steps]
        try:
            of = f" (of {get_spec(task).num_stages})"
        except UnknownTaskError:  # a task registered by the user outside the table
            of = ""
        success = [f"### {task}: every seed", "",
                   "Success rate at each evaluation; in brackets the policy prior's, for the "
                   "methods that plan. BC: the phase-1 BC policy's success; >= BC from: the "
                   "step from which every evaluation is at or above it.", "",
                   _md_row(["run", *step_head, "BC", ">= BC from"]),
                   "|" + "---|" * (len(steps) + 3)]  # fmt: skip
        stage = [f"### {task}: highest stage, every seed", "",
                 f"Mean highest stage reached{of} over the evaluation episodes; in brackets "
                 "the policy prior's. BC: the phase-1 BC policy's.", "",
                 _md_row(["run", *step_head, "BC"]),
                 "|" + "---|" * (len(steps) + 2)]  # fmt: skip
        for method, _ in keys:
            for seed, results in sorted(summary.runs[(method, task)].items()):
                by_step = {int(p["step"]): p for p in results["curve"]}
                name = f"{method} s{seed}"
                bc_rate = _bc_success(results)
                if bc_rate is None:
                    tail = ["-", "-"]
                else:
                    since = above_bc_from(results["curve"], float(bc_rate))
                    tail = [f"{float(bc_rate):.1f}", "never" if since is None else str(since)]
                rates = [_cell(by_step.get(s), "success_rate") for s in steps]
                stages = [_cell(by_step.get(s), "max_stage") for s in steps]
                success.append(_md_row([name, *rates, *tail]))
                stage.append(
                    _md_row([name, *stages, _cell(_bc_point(results), "max_stage") or "-"])
                )
        lines += ["", *success, "", *stage]
    return lines


def _markdown(summary: Summary, sweep_dir: Path) -> str:
    lines = [
        f"# Sweep summary: {sweep_dir}",
        "",
        "Success rate at the last evaluation step all seeds of a (method, task) share: mean "
        "over seeds with a 95 % confidence interval (percentile bootstrap over seeds, 10,000 "
        "resamples, with >= 2 seeds; Wilson interval over the evaluation episodes with one "
        "seed). Max stage: mean highest stage reached; prior: the policy prior's success "
        "(methods that plan); BC: the phase-1 BC policy's; h / 100k: wall-clock hours per "
        "100k interactions (mean over seeds). Every step is in summary.csv.",
        "",
        _md_row(list(_COLUMNS)),
        "|" + "---|" * len(_COLUMNS),
    ]
    lines += [_md_row(_cells(row)) for row in summary.final_rows]
    lines += _seed_tables(summary)
    if summary.notes:
        lines += ["", "Notes:", "", *[f"- {note}" for note in summary.notes]]
    return "\n".join(lines) + "\n"


def _plot_task(task: str, rows: list[SummaryRow], path: Path) -> None:
    matplotlib = require("matplotlib", "harness", "the harness report's plots")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # success (with its interval) beside the mean highest stage: early in training, or on
    # a hard task, the stage is where progress shows before any episode succeeds
    fig, (ax, ax_stage) = plt.subplots(1, 2, figsize=(10, 3.6))
    how = set()
    for i, method in enumerate(dict.fromkeys(r.method for r in rows)):
        mine = [r for r in rows if r.method == method and r.step is not None]
        if not mine:
            continue
        steps = np.array([r.step for r in mine])
        low, high = np.array([r.ci_low for r in mine]), np.array([r.ci_high for r in mine])
        label = f"{method} ({mine[-1].seeds} seed{'s' * (mine[-1].seeds != 1)})"
        ax.plot(steps, [r.success_mean for r in mine], marker="o", color=f"C{i}", label=label)
        ok = np.isfinite(low) & np.isfinite(high)
        if ok.any():
            ax.fill_between(steps[ok], low[ok], high[ok], color=f"C{i}", alpha=0.2, lw=0)
        ax_stage.plot(steps, [r.max_stage_mean for r in mine], marker="o", color=f"C{i}",
                      label=label)  # fmt: skip
        how.update(r.ci_method for r in mine)
    ax.set_ylim(-0.05, 1.05)
    ax.set_ylabel("success rate")
    ax.set_title(f"{task} (shaded: 95 % CI, {'; '.join(sorted(how - {'none'})) or 'none'})",
                 fontsize=9)  # fmt: skip
    ax_stage.set_ylabel("highest stage reached (mean over seeds)")
    try:
        ax_stage.set_ylim(-0.05, get_spec(task).num_stages + 0.05)
    except UnknownTaskError:  # a task registered by the user outside the table
        ax_stage.set_ylim(bottom=-0.05)
    limits = interaction_limits([r.step for r in rows if r.step is not None])
    for a in (ax, ax_stage):
        a.set_xlabel("interactions")
        a.set_xlim(*limits)
        a.legend(fontsize=7)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def print_table(summary: Summary, *, title: str = "sweep summary", width: int | None = None):
    """Print the final rows as a rich table."""
    from rich.console import Console
    from rich.table import Table

    table = Table(title=title)
    for column in _COLUMNS:
        table.add_column(column)
    for row in summary.final_rows:
        table.add_row(*_cells(row))
    # a pipe or a log file gets a wide table rather than rich's 80 columns
    console = Console(width=width or (None if sys.stdout.isatty() else 140))
    console.print(table)
    for note in summary.notes:
        console.print(f"note: {note}", markup=False, highlight=False)


def write_report(
    sweep_dir: str | Path,
    *,
    plots: bool = True,
    n_resamples: int = 10_000,
    show: bool = True,
    width: int | None = None,
) -> Summary:
    """Write summary.csv, summary.md and success_<Task>.png into ``sweep_dir``; print the
    table when ``show``."""
    sweep_dir = Path(sweep_dir)
    if not sweep_dir.is_dir():
        raise FileNotFoundError(f"no sweep folder at {sweep_dir}")
    summary = summarize(sweep_dir, n_resamples=n_resamples)
    if not summary.rows:
        raise ResultsError(f"no {RESULTS_FILE} and no {SWEEP_FILE} under {sweep_dir}")
    write_text(sweep_dir / "summary.csv", _csv(summary))
    write_text(sweep_dir / "summary.md", _markdown(summary, sweep_dir))
    if plots:
        for task in dict.fromkeys(r.task for r in summary.rows):
            rows = [r for r in summary.rows if r.task == task]
            if any(r.step is not None for r in rows):
                _plot_task(task, rows, sweep_dir / f"success_{task}.png")
    if show:
        print_table(summary, title=f"sweep summary: {sweep_dir}", width=width)
    return summary
