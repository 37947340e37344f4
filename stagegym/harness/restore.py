"""Put a results page's committed curves back into a sweep folder, for its report.

A results page keeps each run's ``results.json`` (``curves/<run>.json``, or
``curves/<run>/results.json`` beside the run's other logs). On a machine without the run
folders (``runs/`` is not committed), :func:`restore_runs` writes each one to
``<sweep>/archive/<run>/results.json`` with a ``harness.json`` naming the run's method (read
off its name with the spec's plan), so that ``stagegym harness report <sweep>`` tables the
archived runs beside live ones. Archived runs have no checkpoints and are never resumed; a
run that has a live folder under ``<sweep>/runs`` is left out.

Example:
    >>> import json, tempfile
    >>> from pathlib import Path
    >>> from stagegym.harness.spec import SweepSpec
    >>> root = Path(tempfile.mkdtemp())
    >>> spec = SweepSpec(methods=["ppo"], tasks=["ToyPickPlace"], seeds=[1, 2], steps=200,
    ...                  sweep_dir=root / "sweep")
    >>> curves = root / "curves"
    >>> (curves / "ToyPickPlace-ppo-s2").mkdir(parents=True)
    >>> _ = (curves / "ToyPickPlace-ppo-s1.json").write_text(json.dumps({"curve": []}))
    >>> _ = (curves / "ToyPickPlace-ppo-s2" / "results.json").write_text("{}")
    >>> restore_runs(spec, curves)
    ['ToyPickPlace-ppo-s1', 'ToyPickPlace-ppo-s2']
    >>> json.loads((root / "sweep/archive/ToyPickPlace-ppo-s1/harness.json").read_text())["method"]
    'ppo'
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable
from pathlib import Path

from stagegym.atomic import write_json
from stagegym.errors import HarnessError
from stagegym.evaluation import RESULTS_FILE
from stagegym.harness.runner import RUN_FILE
from stagegym.harness.spec import SweepSpec

__all__ = ["restore_runs"]


def _committed(curves: Path) -> dict[str, Path]:
    """Run name -> its committed ``results.json``, in either layout."""
    found = {path.stem: path for path in curves.glob("*.json")}
    for path in curves.glob(f"*/{RESULTS_FILE}"):
        found.setdefault(path.parent.name, path)
    return dict(sorted(found.items()))


def restore_runs(
    spec: SweepSpec,
    curves: str | Path,
    *,
    skip: Iterable[str] = (),
    echo: Callable[[str], None] = lambda _: None,
) -> list[str]:
    """Archive the runs of ``curves`` (a results page's ``curves/`` folder) that ``spec``
    plans into ``spec.sweep_dir/archive``; returns their names. A run the spec does not plan,
    one in ``skip`` and one with a live folder are left out, each said through ``echo``."""
    curves = Path(curves)
    if not curves.is_dir():
        raise HarnessError(f"{curves}: no such folder of committed curves")
    sweep_dir = Path(spec.sweep_dir)
    methods = {run.name: run.method for run in spec.plan()}
    skip, done = set(skip), []
    for run, path in _committed(curves).items():
        if run in skip:
            continue
        if run not in methods:
            echo(f"{path}: the spec plans no run of that name; left out")
            continue
        if (sweep_dir / "runs" / run).exists():
            echo(f"{run}: a live run exists; left out")
            continue
        try:
            results = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise HarnessError(f"{path}: unreadable results ({exc})") from exc
        target = sweep_dir / "archive" / run
        target.mkdir(parents=True, exist_ok=True)
        write_json(target / RESULTS_FILE, results)
        write_json(target / RUN_FILE, {"method": methods[run], "restored_from": str(path)})
        done.append(run)
    return done
