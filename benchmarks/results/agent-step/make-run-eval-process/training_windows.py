"""Seconds a `make run` console log's phase 2 took over stretches of 800 steps that hold no
evaluation pause of the training process (1100-1900, ..., 5100-5900).

Usage, from benchmarks/results/agent-step:
    python make-run-eval-process/training_windows.py LOG [...]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parents[1]))
from progress_gaps import first_seen

WINDOWS = [(1100, 1900), (2100, 2900), (3100, 3900), (4100, 4900), (5100, 5900)]

for path in sys.argv[1:]:
    seen = first_seen(path)
    parts = [f"{a}-{b}: {seen[b] - seen[a]} s" for a, b in WINDOWS]
    print(f"{path}: " + "; ".join(parts))
