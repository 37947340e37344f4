"""Scalar logging to CSV and TensorBoard with namespaced keys (``train/...``, ``eval/...``).

TensorBoard draws every tag against one x axis. A namespace whose steps count something else
(DEMO3's phase 1, ``bc/...``, counts BC updates, not interactions) is named for its axis
there: ``axes={"bc": "bc_step"}`` writes ``bc/eval/success_rate`` as the TensorBoard tag
``bc_by_bc_step/eval/success_rate`` (the CSV keeps the key and calls the axis ``step``).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from stagegym.csvlog import CSVLog
from stagegym.extras import require

__all__ = ["Logger"]


class Logger:
    """Writes each ``log(step, metrics)`` call to ``<run>/<namespace>.csv`` (one file per key
    prefix, one row per step: calls at one step share its row) and to TensorBoard under
    ``<run>/tb``.

    ``keep_until`` maps a namespace to the last step a resumed run keeps in its CSV (its
    checkpoint's step; rows after it are logged again); an existing CSV of a namespace not
    named there starts empty, as for a fresh run. ``axes`` maps a namespace to what its steps
    count when that is not the run's common x axis: its TensorBoard tags become
    ``<namespace>_by_<axis>/...`` (:meth:`tensorboard_tag`).

    Example:
        >>> import tempfile, pathlib
        >>> run = pathlib.Path(tempfile.mkdtemp())
        >>> logger = Logger(run, tensorboard=False, axes={"bc": "bc_step"})
        >>> logger.log(100, {"train/loss": 0.5}); logger.log(100, {"train/success": 1.0})
        >>> logger.close()
        >>> (run / "train.csv").read_text().splitlines()
        ['step,train/loss,train/success', '100,0.5,1.0']
        >>> logger.tensorboard_tag("bc/eval/success_rate"), logger.tensorboard_tag("train/loss")
        ('bc_by_bc_step/eval/success_rate', 'train/loss')
    """

    def __init__(
        self,
        run_dir: str | Path,
        tensorboard: bool = True,
        keep_until: Mapping[str, int] | None = None,
        axes: Mapping[str, str] | None = None,
    ) -> None:
        self.run_dir = Path(run_dir)
        self.axes = dict(axes or {})
        self.run_dir.mkdir(parents=True, exist_ok=True)
        keep = dict(keep_until or {})
        # every namespace's CSV is cut now, also one this run will not log to again
        self._csv = {
            path.stem: CSVLog(path, keep_until=keep.get(path.stem, -1))
            for path in sorted(self.run_dir.glob("*.csv"))
        }
        self._tb = None
        if tensorboard:
            require("tensorboard", "agent", "the DEMO3 run's tb/ logs")
            from torch.utils.tensorboard import SummaryWriter

            self._tb = SummaryWriter(str(self.run_dir / "tb"))

    def log(self, step: int, metrics: Mapping[str, float]) -> None:
        groups: dict[str, dict[str, float]] = {}
        for key, value in metrics.items():
            namespace = key.split("/", 1)[0] if "/" in key else "misc"
            groups.setdefault(namespace, {})[key] = float(value)
            if self._tb is not None:
                self._tb.add_scalar(self.tensorboard_tag(key), float(value), step)
        for namespace, values in groups.items():
            if namespace not in self._csv:
                self._csv[namespace] = CSVLog(self.run_dir / f"{namespace}.csv")
            self._csv[namespace].log(step, values)

    def tensorboard_tag(self, key: str) -> str:
        """The TensorBoard tag of ``key``: the key itself, or, in a namespace of ``axes``,
        the key with its namespace renamed ``<namespace>_by_<axis>``."""
        namespace, sep, rest = key.partition("/")
        if sep and namespace in self.axes:
            return f"{namespace}_by_{self.axes[namespace]}/{rest}"
        return key

    def close(self) -> None:
        for log in self._csv.values():
            log.close()
        if self._tb is not None:
            self._tb.close()
