"""Scalar logging to CSV and TensorBoard with namespaced keys (``train/...``, ``eval/...``)."""

from __future__ import annotations

import csv
from collections.abc import Mapping
from pathlib import Path

__all__ = ["Logger"]


class Logger:
    """Appends each ``log(step, metrics)`` call to ``<run>/<namespace>.csv`` (one file per
    key prefix, so resumed runs keep appending) and to TensorBoard under ``<run>/tb``."""

    def __init__(self, run_dir: str | Path, tensorboard: bool = True) -> None:
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self._tb = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self._tb = SummaryWriter(str(self.run_dir / "tb"))

    def log(self, step: int, metrics: Mapping[str, float]) -> None:
        groups: dict[str, dict[str, float]] = {}
        for key, value in metrics.items():
            namespace = key.split("/", 1)[0] if "/" in key else "misc"
            groups.setdefault(namespace, {})[key] = float(value)
            if self._tb is not None:
                self._tb.add_scalar(key, float(value), step)
        for namespace, values in groups.items():
            path = self.run_dir / f"{namespace}.csv"
            row = {"step": step, **values}
            new = not path.exists()
            fields = list(row)
            if not new:
                with path.open() as f:
                    header = next(csv.reader(f), [])
                fields = header + [k for k in row if k not in header]
                if fields != header:  # a new key: rewrite with the wider header
                    with path.open() as f:
                        rows = list(csv.DictReader(f))
                    with path.open("w", newline="") as f:
                        writer = csv.DictWriter(f, fieldnames=fields)
                        writer.writeheader()
                        writer.writerows(rows)
                    new = False
            with path.open("a", newline="") as f:
                writer = csv.DictWriter(f, fieldnames=fields)
                if new:
                    writer.writeheader()
                writer.writerow(row)

    def close(self) -> None:
        if self._tb is not None:
            self._tb.close()
