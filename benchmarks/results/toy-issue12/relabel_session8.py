"""Session 8: the default annealing changed; relabel the runs made under the old default
(paper alpha0) as @paper variants and the demo3@anneal5k runs (now the default) as demo3.
Kept as the record of what was done, once, with the session-8 specs (it expects the
pre-session-8 folder names); since session 10 ``stagegym harness rename`` does the same
from the command line:

    python benchmarks/results/toy-issue12/relabel_session8.py [SWEEPS_DIR (runs/sweeps)]
"""

import sys

from stagegym.harness.rename import rename_runs
from stagegym.harness.spec import SweepSpec


def relabel(spec_file, sweep_dir, moves):
    spec = SweepSpec.from_file(spec_file, sweep_dir=sweep_dir)
    rename_runs(spec, {old: method for old, method, _seed, _task in moves}, echo=print)


def main(root: str) -> None:
    toy = "StageGym/ToyPickPlace-v0"
    moves = []
    for s in (1, 2, 3):
        moves += [
            (f"ToyPickPlace-demo3-s{s}", "demo3@paper", s, toy),
            (f"ToyPickPlace-modem-s{s}", "modem@paper", s, toy),
        ]
    for s in (1, 2, 3):
        moves.append((f"ToyPickPlace-demo3_anneal5k-s{s}", "demo3", s, toy))
    for s in (1, 2):
        moves.append((f"ToyPickPlace-demo3_window10-s{s}", "demo3@window10", s, toy))
    relabel("benchmarks/sweeps/toy.yaml", f"{root}/toy", moves)
    mw = "StageGym/MetaWorldPickPlace-v0"
    relabel(
        "benchmarks/sweeps/pickplace.yaml",
        f"{root}/pickplace",
        [
            ("MetaWorldPickPlace-demo3-s1", "demo3@paper", 1, mw),
            ("MetaWorldPickPlace-modem-s1", "modem@paper", 1, mw),
        ],
    )


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "runs/sweeps")
