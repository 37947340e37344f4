"""Where a `make run` console log's phase 2 spent its time: the seconds between
consecutive steps of its progress bar, summed into the pauses of 3 s or more (the
world-model burst after seeding, the evaluations) and the rest (acting and updating).

Usage: python progress_gaps.py MAKE_RUN_LOG [...]
"""

from __future__ import annotations

import itertools
import re
import sys

BAR = re.compile(r"phase 2: \w+:.*?(\d+)/(\d+) \[(?:(\d+):)?(\d+):(\d+)")


def first_seen(path: str) -> dict[int, int]:
    """Elapsed seconds at which the bar first shows each step."""
    seen: dict[int, int] = {}
    with open(path, errors="ignore") as log:
        text = log.read().replace("\r", "\n")
    for line in text.splitlines():
        match = BAR.search(line)
        if match:
            hours, minutes, seconds = (int(g or 0) for g in match.groups()[2:])
            seen.setdefault(int(match.group(1)), 3600 * hours + 60 * minutes + seconds)
    return seen


def main(paths: list[str]) -> None:
    for path in paths:
        seen = first_seen(path)
        steps = sorted(seen)
        gaps = [(a, seen[b] - seen[a]) for a, b in itertools.pairwise(steps)]
        pauses = [(step, gap) for step, gap in gaps if gap >= 3]
        paused = sum(gap for _, gap in pauses)
        total = seen[steps[-1]] - seen[steps[0]]
        print(
            f"{path}: phase 2 {total} s, of which pauses {paused} s "
            f"({', '.join(f'{gap} s at step {step}' for step, gap in pauses)}), "
            f"acting and updating {total - paused} s"
        )


if __name__ == "__main__":
    main(sys.argv[1:])
