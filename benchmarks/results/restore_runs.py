"""Put a results folder's committed curves back into a sweep folder, for the report.

Each ``curves/<run>.json`` here is a finished or stopped run's ``results.json`` as the
harness wrote it. When the run folders themselves are gone (a new machine: ``runs/`` is not
committed), this writes ``<sweep>/archive/<run>/results.json`` and a ``harness.json`` with
the run's method, read off the file name with the spec's method list, so that
``stagegym harness report <sweep>`` tables the archived runs beside the live ones. Archived
runs have no checkpoints: a rerun of the sweep does not resume them (it makes new ones under
``<sweep>/runs``, which the report then prefers only if they come first in path order, so
archive a run only when no live run of that method and seed exists)::

    python benchmarks/results/restore_runs.py benchmarks/sweeps/toy.yaml \
        benchmarks/results/toy-pickplace-state/curves runs/sweeps/toy [--skip RUN ...]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from stagegym.atomic import write_json
from stagegym.evaluation import RESULTS_FILE
from stagegym.harness.runner import RUN_FILE
from stagegym.harness.spec import SweepSpec


def restore(spec_file: str, curves: Path, sweep_dir: Path, skip: set[str]) -> list[str]:
    spec = SweepSpec.from_file(spec_file, sweep_dir=str(sweep_dir))
    labels = {run.name: run.method for run in spec.plan()}
    done = []
    for path in sorted(curves.glob("*.json")):
        run = path.stem
        if run in skip:
            continue
        if run not in labels:
            print(f"{path.name}: no method of {spec_file} names it; left out")
            continue
        if (sweep_dir / "runs" / run).exists():
            print(f"{run}: a live run exists; left out")
            continue
        target = sweep_dir / "archive" / run
        target.mkdir(parents=True, exist_ok=True)
        write_json(target / RESULTS_FILE, json.loads(path.read_text()))
        write_json(target / RUN_FILE, {"method": labels[run], "restored_from": str(path)})
        done.append(run)
    return done


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("spec")
    parser.add_argument("curves", type=Path)
    parser.add_argument("sweep_dir", type=Path)
    parser.add_argument("--skip", nargs="*", default=[], help="run names to leave out")
    args = parser.parse_args()
    done = restore(args.spec, args.curves, args.sweep_dir, set(args.skip))
    print(f"restored {len(done)} runs into {args.sweep_dir / 'archive'}")


if __name__ == "__main__":
    main()
