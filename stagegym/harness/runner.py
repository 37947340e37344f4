"""Run a sweep: every planned run as a subprocess, locally or on a Ray cluster.

Each run's stdout and stderr go to ``<run dir>/log.txt`` (appended, one header line per
launch). A run whose ``results.json`` is complete at the same budget is skipped; a run whose
folder exists is launched with ``--resume``, so rerunning an interrupted sweep continues
every run where it stopped and a raised budget extends the finished ones (a run already past
a lowered budget is left as is). Only the budget decides what is complete: a sweep with other
learner flags belongs in another ``sweep_dir``. A failed run is reported with its exit code
and the tail of its log while the others go on.

The ``ray`` backend sends the same commands to Ray remote tasks (one CPU each by default;
Ray, not ``jobs``, decides how many run at once);
the sweep folder must then be on a file system every node sees, and every node needs
StageGym and the learners installed in the Python that runs Ray.

Example:
    >>> from stagegym.harness.spec import SweepSpec
    >>> spec = SweepSpec(methods=["ppo"], tasks=["ToyPickPlace"], seeds=[1], steps=200,
    ...                  sweep_dir="/nonexistent/sweep")
    >>> [o.status for o in run_sweep(spec, dry_run=True, echo=lambda line: None)]
    ['planned']
"""

from __future__ import annotations

import contextlib
import os
import shlex
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stagegym.atomic import write_json
from stagegym.errors import HarnessError, ResultsError
from stagegym.evaluation import RESULTS_FILE, read_results
from stagegym.harness.spec import PlannedRun, SweepSpec

__all__ = [
    "LOG_FILE",
    "RUN_FILE",
    "SWEEP_FILE",
    "RunOutcome",
    "SweepInterrupted",
    "existing_state",
    "run_record",
    "run_sweep",
    "stop_children",
]

LOG_FILE = "log.txt"
#: written into each run folder before launch: which method/task/seed/budget it is
RUN_FILE = "harness.json"
#: the resolved spec, written into the sweep folder (the report reads the seed count from it)
SWEEP_FILE = "sweep.json"
_TAIL_LINES = 20


@dataclass
class RunOutcome:
    """What happened to one planned run."""

    run: PlannedRun
    """The run."""
    status: str
    """``skipped`` (complete at this budget), ``done``, ``failed`` or ``planned`` (dry run)."""
    returncode: int | None = None
    """The learner's exit code (None when it was not launched)."""
    log_tail: str = ""
    """The last lines of ``log.txt`` for a failed run."""
    seconds: float = 0.0
    """Wall-clock time of the launch."""
    note: str = ""
    """Why a run was skipped or resumed."""


def existing_state(run: PlannedRun) -> tuple[str, str]:
    """``(state, note)``: ``complete`` (results.json complete at this budget), ``beyond`` (it
    already holds more steps than the budget; left as is), ``resume`` (the folder exists) or
    ``new``."""
    if not run.path.exists():
        return "new", ""
    try:
        results = read_results(run.path / RESULTS_FILE)
    except ResultsError:
        return "resume", "resuming (no complete results.json yet)"
    steps, budget = int(results["steps"]), int(results["budget"])
    if results["complete"] and budget == run.budget:
        return "complete", f"complete at {budget} steps"
    if steps > run.budget:
        return "beyond", f"holds {steps} steps, more than the {run.budget} asked: left as is"
    return "resume", f"resuming at {steps} of {run.budget} steps"


def _child_env() -> dict[str, str]:
    env = dict(os.environ)
    # one BLAS/OpenMP thread per run: runs share the cores, and oversubscribed torch threads
    # wait on each other (measured 10-200x slower on a loaded machine)
    env.setdefault("OMP_NUM_THREADS", "1")
    env.setdefault("MKL_NUM_THREADS", "1")
    env.setdefault("PYTHONUNBUFFERED", "1")  # the log shows progress as it happens
    return env


def _tail(path: Path, lines: int = _TAIL_LINES) -> str:
    try:
        text = path.read_text(errors="replace")
    except OSError:
        return ""
    return "\n".join(text.splitlines()[-lines:])


class SweepInterrupted(HarnessError):
    """A signal stopped the sweep; its runs were stopped too and resume on the next run."""


#: the trainers this process runs now (``execute``), stopped with it on a signal
_children: set[subprocess.Popen] = set()
_children_lock = threading.Lock()


def execute(command: Sequence[str], run_path: str | Path, cwd: str | None = None) -> int:
    """Run ``command`` with its output appended to ``run_path/log.txt``; its exit code."""
    run_path = Path(run_path)
    run_path.mkdir(parents=True, exist_ok=True)
    with open(run_path / LOG_FILE, "a") as log:
        stamp = time.strftime("%Y-%m-%d %H:%M:%S")
        log.write(f"\n=== {stamp} {shlex.join(command)}\n")
        log.flush()
        try:
            child = subprocess.Popen(
                list(command), stdout=log, stderr=subprocess.STDOUT, env=_child_env(), cwd=cwd
            )
        except OSError as exc:  # e.g. the interpreter is missing on a cluster node
            log.write(f"cannot start the run: {exc}\n")
            return 127
        with _children_lock:
            _children.add(child)
        try:
            return child.wait()
        finally:
            with _children_lock:
                _children.discard(child)


def stop_children(grace: float = 30.0) -> int:
    """Send SIGTERM to every trainer :func:`execute` runs, SIGKILL to those still alive
    after ``grace`` seconds; returns how many there were."""
    with _children_lock:
        children = list(_children)
    for child in children:
        with contextlib.suppress(ProcessLookupError):
            child.terminate()
    deadline = time.monotonic() + grace
    for child in children:
        try:
            child.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()
    return len(children)


@contextlib.contextmanager
def _signals_stop_the_sweep() -> Any:
    """SIGTERM (and SIGINT) in the main thread: stop the trainers, then raise
    :class:`SweepInterrupted` saying how to resume (no orphaned trainers, no wait for them)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        raise SweepInterrupted(signal.Signals(signum).name)

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


def _execute_remote(command: list[str], run_path: str, driver_python: str, cwd: str) -> int:
    # a cluster node runs its own interpreter (the one that runs Ray), which need not sit at
    # the driver's path; the driver's working folder is used where the node has it
    if command and command[0] == driver_python:
        command = [sys.executable, *command[1:]]
    return execute(command, run_path, cwd=cwd if os.path.isdir(cwd) else None)


def run_record(run: PlannedRun, *, resume: bool) -> dict[str, Any]:
    """The ``harness.json`` of ``run`` (``RUN_FILE``): its method, task, seed, budget and the
    command that trains it."""
    return {"method": run.method, "task": run.task, "seed": run.seed, "budget": run.budget,
            "eval_every": run.eval_every, "eval_episodes": run.eval_episodes,
            "command": run.command(resume=resume)}  # fmt: skip


def _prepare(run: PlannedRun, resume: bool) -> list[str]:
    record = run_record(run, resume=resume)
    write_json(run.path / RUN_FILE, record)
    return record["command"]


def _finish(run: PlannedRun, returncode: int, seconds: float) -> RunOutcome:
    if returncode == 0:
        return RunOutcome(run, "done", returncode, seconds=seconds)
    return RunOutcome(run, "failed", returncode, _tail(run.path / LOG_FILE), seconds)


def _import_ray():
    try:
        import ray
    except ModuleNotFoundError as exc:
        if exc.name != "ray":
            raise
        raise HarnessError(
            "the ray backend needs Ray: pip install 'stagegym[cluster]' (or run with "
            "--backend local)"
        ) from None
    return ray


def run_sweep(
    spec: SweepSpec,
    *,
    backend: str = "local",
    address: str | None = None,
    cpus_per_run: float = 1.0,
    dry_run: bool = False,
    progress: bool = True,
    echo: Callable[[str], None] | None = None,
) -> list[RunOutcome]:
    """Run every planned run not yet complete; one :class:`RunOutcome` per run, in plan order.

    ``backend`` is ``local`` (``spec.jobs`` subprocesses at once) or ``ray`` (Ray remote tasks
    of ``cpus_per_run`` CPUs on the cluster at ``address``, or the one ``ray.init`` already
    started, or a new local one). ``dry_run`` prints the commands and launches nothing.
    """
    from tqdm.auto import tqdm

    if backend not in ("local", "ray"):
        raise HarnessError(f"backend must be 'local' or 'ray', got {backend!r}")
    echo = echo or print
    runs = spec.plan()
    outcomes: dict[int, RunOutcome] = {}
    todo: list[tuple[int, PlannedRun, bool]] = []
    for i, run in enumerate(runs):
        state, note = existing_state(run)
        if state in ("complete", "beyond"):
            outcomes[i] = RunOutcome(run, "skipped", note=note)
        else:
            todo.append((i, run, state == "resume"))
            if dry_run:
                outcomes[i] = RunOutcome(run, "planned", note=note)
    if dry_run:
        resumes = {i: resume for i, _, resume in todo}
        for i, run in enumerate(runs):
            if outcomes[i].status == "skipped":
                echo(f"# skip {run.name}: {outcomes[i].note}")
            else:
                echo(shlex.join(run.command(resume=resumes[i])))
        return [outcomes[i] for i in range(len(runs))]

    write_json(Path(spec.sweep_dir) / SWEEP_FILE, spec.to_dict())
    bar = tqdm(total=len(runs), initial=len(runs) - len(todo), desc="runs", unit="run",
               disable=not progress)  # fmt: skip
    failed = 0

    def record(i: int, outcome: RunOutcome) -> None:
        nonlocal failed
        outcomes[i] = outcome
        bar.update(1)
        if outcome.status == "failed":
            failed += 1
            bar.set_postfix(failed=failed)
            tqdm.write(
                f"run {outcome.run.name} failed with exit code {outcome.returncode}; the end of "
                f"{outcome.run.path / LOG_FILE}:\n{outcome.log_tail}",
                file=sys.stderr,
            )

    try:
        if backend == "local":
            _run_local(todo, spec.jobs, record)
        else:
            _run_ray(todo, address, cpus_per_run, record)
    finally:
        bar.close()
    return [outcomes[i] for i in range(len(runs))]


def _run_local(todo, jobs: int, record) -> None:
    stopping = threading.Event()

    def launch(run: PlannedRun, resume: bool) -> RunOutcome | None:
        if stopping.is_set():
            return None
        started = time.monotonic()
        returncode = execute(_prepare(run, resume), run.path)
        return _finish(run, returncode, time.monotonic() - started)

    pool = ThreadPoolExecutor(max_workers=jobs)
    futures = {pool.submit(launch, run, resume): i for i, run, resume in todo}
    try:
        with _signals_stop_the_sweep():
            for future in as_completed(futures):
                outcome = future.result()
                if outcome is not None:
                    record(futures[future], outcome)
    except SweepInterrupted as exc:
        # queued runs must not start, running ones stop here: the next sweep resumes them
        stopping.set()
        pool.shutdown(wait=False, cancel_futures=True)
        stopped = stop_children()
        raise SweepInterrupted(
            f"stopped by {exc}: {stopped} run(s) interrupted; run the same command again to "
            "resume them from their checkpoints"
        ) from None
    finally:
        pool.shutdown(wait=True)


def _run_ray(todo, address: str | None, cpus_per_run: float, record) -> None:
    ray = _import_ray()
    started_here = not ray.is_initialized()
    if started_here:
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    try:
        remote = ray.remote(num_cpus=cpus_per_run, max_retries=0)(_execute_remote)
        pending = {}
        for i, run, resume in todo:
            command = _prepare(run, resume)
            ref = remote.remote(command, str(run.path), sys.executable, os.getcwd())
            pending[ref] = (i, run, time.monotonic())
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                i, run, started = pending.pop(ref)
                try:
                    returncode = int(ray.get(ref))
                except ray.exceptions.RayError as exc:  # the worker or its node died
                    returncode = -1
                    with open(run.path / LOG_FILE, "a") as log:
                        log.write(f"ray task failed: {exc}\n")
                record(i, _finish(run, returncode, time.monotonic() - started))
    finally:
        if started_here:
            ray.shutdown()
