"""A step-keyed CSV log that a resumed run continues: one row per step, one header, rows past
the checkpoint dropped. Both trainers write their CSVs through it (DEMO3's
``train.csv``/``eval.csv``/``bc.csv``, SB3's ``progress.csv`` via a ``KVWriter``).

Why not SB3's ``CSVOutputFormat``: SB3 is an optional extra that ``demo3_agent`` must not
need, and its writer truncates the file it opens (a resume loses the run so far), has no step
column and writes two rows when two dumps share a step.

The rows live in memory too (a run logs a few thousand at most), so the file is never read
back after opening: a row is appended once; a second call at the same step merges into the
last row (the file is cut at that row and it is written again); a key seen for the first time
widens the header, rewriting the file once from memory. Steps must increase.

Example:
    >>> import tempfile, pathlib
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "train.csv"
    >>> log = CSVLog(path)
    >>> log.log(100, {"loss": 1.0}); log.log(100, {"success": 0.0}); log.log(200, {"loss": 0.5})
    >>> log.close()
    >>> print(path.read_text().strip())
    step,loss,success
    100,1.0,0.0
    200,0.5,
    >>> resumed = CSVLog(path, keep_until=100)  # resumed from a checkpoint at step 100
    >>> resumed.steps
    [100]
    >>> resumed.close()
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from stagegym.atomic import write_text

__all__ = ["CSVLog"]


class CSVLog:
    """Rows ``{step_key: step, **values}`` in ``path``.

    ``keep_until``: on opening, keep the rows of an existing file with step <= it (a resume
    from a checkpoint at that step: what was logged after it is logged again); ``None`` keeps
    every row, ``-1`` (or no file) starts empty. Rows of an older file whose step does not
    increase are dropped too.
    """

    def __init__(
        self, path: str | os.PathLike, *, step_key: str = "step", keep_until: int | None = -1
    ) -> None:
        self.path = Path(path)
        self.step_key = step_key
        self.fields: list[str] = [step_key]
        self.rows: list[dict[str, Any]] = []
        if self.path.exists() and keep_until != -1:
            self._load(keep_until)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._rewrite()
        self._file = self.path.open("a", newline="")
        self._last_offset = 0  # where the last row starts (a same-step call rewrites it)
        self._mark_last_row()

    @property
    def steps(self) -> list[int]:
        return [row[self.step_key] for row in self.rows]

    def _load(self, keep_until: int | None) -> None:
        with self.path.open(newline="") as f:
            reader = csv.DictReader(f)
            self.fields = list(reader.fieldnames or [self.step_key])
            if self.step_key not in self.fields:
                self.fields.insert(0, self.step_key)
            for row in reader:
                step = _as_step(row.get(self.step_key))
                if step is None or (keep_until is not None and step > keep_until):
                    continue
                if self.rows and step <= self.rows[-1][self.step_key]:
                    continue  # an older resume's repeated stretch
                row = {k: v for k, v in row.items() if k is not None and v not in ("", None)}
                self.rows.append({**row, self.step_key: step})

    def _render(self, rows: list[dict[str, Any]], header: bool) -> str:
        out = io.StringIO()
        writer = csv.DictWriter(out, fieldnames=self.fields, lineterminator="\n")
        if header:
            writer.writeheader()
        writer.writerows(rows)
        return out.getvalue()

    def _rewrite(self) -> None:
        write_text(self.path, self._render(self.rows, header=True))

    def log(self, step: int, values: Mapping[str, Any]) -> None:
        """Add ``values`` at ``step`` (merged into the last row if it has that step)."""
        step = int(step)
        last = self.rows[-1][self.step_key] if self.rows else None
        if last is not None and step < last:
            raise ValueError(f"{self.path}: step {step} logged after step {last}")
        new_keys = [k for k in values if k not in self.fields and k != self.step_key]
        if step == last:
            self.rows[-1].update(values)
        else:
            self.rows.append({self.step_key: step, **values})
        if new_keys:
            self.fields.extend(new_keys)
            self._file.close()
            self._rewrite()
            self._file = self.path.open("a", newline="")
            self._mark_last_row()
            return
        if step == last:
            self._file.seek(self._last_offset)
            self._file.truncate()
        else:
            self._last_offset = self._file.tell()
        self._file.write(self._render(self.rows[-1:], header=False))
        self._file.flush()

    def _mark_last_row(self) -> None:
        last = self._render(self.rows[-1:], header=False).encode() if self.rows else b""
        self._last_offset = self._file.tell() - len(last)

    def close(self) -> None:
        self._file.close()


def _as_step(raw: str | None) -> int | None:
    try:
        value = float(raw) if raw not in (None, "") else math.nan
    except ValueError:
        return None
    return None if math.isnan(value) else int(value)
