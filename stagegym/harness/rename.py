"""Give a sweep's runs new method labels when a default changes.

When a learner's default changes, the runs made under the old default are no longer what
their method name means: they become a variant (``demo3@wide``), and the variant that became
the default takes the plain name. :func:`rename_runs` moves each run folder to the name the
(changed) spec plans for its new method and rewrites its ``harness.json`` as the runner
would, keeping the old name, method and command under ``"renamed"`` (a list, one entry per
rename), so the report groups it under its new label and a rerun resumes it there.

Every move is checked before anything moves (the source exists and no trainer holds it, the
new method is in the spec, no other run holds the new name), and the moves go through
temporary names, so labels can be swapped in one call. The trainers' ``--resume`` still
compares the recorded config field by field with the new method's flags, so a run given a
label whose flags differ from its own stops with an error naming the field when it is
resumed.

Example:
    >>> import json, tempfile
    >>> from pathlib import Path
    >>> from stagegym.harness.spec import SweepSpec
    >>> root = Path(tempfile.mkdtemp())
    >>> spec = SweepSpec(methods=["ppo", "ppo@wide"], tasks=["ToyPickPlace"], seeds=[1],
    ...                  steps=200, sweep_dir=root, extra_args={"ppo@wide": "--n-steps 64"})
    >>> old = root / "runs" / "ToyPickPlace-ppo-s1"
    >>> old.mkdir(parents=True)
    >>> _ = (old / "harness.json").write_text(json.dumps(
    ...     {"method": "ppo", "task": "StageGym/ToyPickPlace-v0", "seed": 1, "command": []}))
    >>> [p.name for p in rename_runs(spec, {"ToyPickPlace-ppo-s1": "ppo@wide"})]
    ['ToyPickPlace-ppo_wide-s1']
    >>> json.loads((root / "runs" / "ToyPickPlace-ppo_wide-s1" / "harness.json").read_text())[
    ...     "renamed"][0]["from"]
    'ToyPickPlace-ppo-s1'
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Mapping
from pathlib import Path

from stagegym.atomic import write_json
from stagegym.errors import HarnessError, RunLockedError
from stagegym.harness.runner import RUN_FILE, run_record
from stagegym.harness.spec import PlannedRun, SweepSpec
from stagegym.runlock import RunLock

__all__ = ["rename_runs"]


def _planned(
    spec: SweepSpec, planned: Mapping[tuple[str, int, str], PlannedRun], old: Path, method: str
) -> PlannedRun:
    """The spec's run (``planned``: its plan by method, seed and task) for ``method`` at the
    seed and task ``old`` was made for."""
    try:
        record = json.loads((old / RUN_FILE).read_text())
        seed, task = int(record["seed"]), str(record["task"])
    except (OSError, ValueError, KeyError) as exc:
        message = f"{old}: no readable {RUN_FILE} with a seed and task ({exc})"
        raise HarnessError(message) from exc
    if (method, seed, task) in planned:
        return planned[(method, seed, task)]
    raise HarnessError(
        f"{old.name} -> {method}: the spec plans no {method!r} run of {task} at seed {seed} "
        f"(its methods: {', '.join(spec.methods)}; its seeds: {spec.seeds})"
    )


def rename_runs(
    spec: SweepSpec, moves: Mapping[str, str], *, echo: Callable[[str], None] | None = None
) -> list[Path]:
    """Move each run folder ``old name -> new method`` (folders under
    ``<spec.sweep_dir>/runs``) to the spec's folder for that method, same seed and task;
    returns the new folders in the order of ``moves``. Raises
    :class:`~stagegym.errors.HarnessError` before moving anything if a move is impossible."""
    runs_dir = Path(spec.sweep_dir) / "runs"
    planned = {(run.method, run.seed, run.task): run for run in spec.plan()}
    plan: list[tuple[Path, PlannedRun]] = []
    for name, method in moves.items():
        old = runs_dir / name
        if not old.is_dir():
            raise HarnessError(f"no run folder {old}")
        try:  # a trainer writing the folder would go on writing under the old name
            RunLock(old).acquire().release()
        except RunLockedError as exc:
            raise HarnessError(f"cannot rename {old.name}: {exc}") from None
        plan.append((old, _planned(spec, planned, old, method)))
    sources = {old for old, _ in plan}
    targets = [run.path for _, run in plan]
    if len(set(targets)) != len(targets):
        raise HarnessError("two runs would get the same name: " + ", ".join(sorted(
            {p.name for p in targets if targets.count(p) > 1})))  # fmt: skip
    for _, run in plan:
        if run.path.exists() and run.path not in sources:
            raise HarnessError(f"{run.path} exists and is not renamed itself: move it first")
    staged = []
    for old, run in plan:  # via temporary names, so that labels can swap
        tmp = old.with_name(f".renaming-{old.name}")
        os.replace(old, tmp)
        staged.append((old, tmp, run))
    for old, tmp, run in staged:
        os.replace(tmp, run.path)
        record = json.loads((run.path / RUN_FILE).read_text())
        history = record.get("renamed", [])
        if "relabelled" in record:  # an earlier relabelling script's single entry
            history = [record["relabelled"], *history]
        write_json(
            run.path / RUN_FILE,
            {**run_record(run, resume=True),
             "renamed": [*history, {"from": old.name, "method": record.get("method"),
                                    "command": record.get("command")}]},
        )  # fmt: skip
        if echo:
            echo(f"{old.name} -> {run.path.name} ({record.get('method')} -> {run.method})")
    return [run.path for _, run in plan]
