"""Session 8: the default annealing changed; relabel the runs made under the old default
(paper alpha0) as @paper variants and the demo3@anneal5k runs (now the default) as demo3.
Writes harness.json as the harness would for the new spec (stagegym.harness.runner._prepare).
Kept as the record of what was done, once; it expects the pre-session-8 folder names:

    python benchmarks/results/toy-issue12/relabel_session8.py [SWEEPS_DIR (runs/sweeps)]
"""

import json
import shutil
import sys
from pathlib import Path

from stagegym.atomic import write_json
from stagegym.harness.spec import SweepSpec


def relabel(spec_file, sweep_dir, moves):
    spec = SweepSpec.from_file(spec_file, sweep_dir=sweep_dir)
    runs = {(r.method, r.seed, r.task): r for r in spec.plan()}
    for old, method, seed, task in moves:
        run = runs[(method, seed, task)]
        src = Path(sweep_dir) / "runs" / old
        if not src.exists():
            print("missing", src)
            continue
        if src != run.path:
            assert not run.path.exists(), run.path
            shutil.move(str(src), str(run.path))
        before = json.loads((run.path / "harness.json").read_text())
        write_json(
            run.path / "harness.json",
            {
                "method": run.method,
                "task": run.task,
                "seed": run.seed,
                "budget": run.budget,
                "eval_every": run.eval_every,
                "eval_episodes": run.eval_episodes,
                "command": run.command(resume=True),
                "relabelled": {
                    "from": old,
                    "method": before["method"],
                    "command": before["command"],
                },
            },
        )
        print(old, "->", run.path.name)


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
