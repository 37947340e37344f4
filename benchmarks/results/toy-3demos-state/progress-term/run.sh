#!/usr/bin/env bash
# A method of the 3-demo sweep with its learned term fixed (progress_term.py), its sweep
# arguments, seeds "$@" one after another. MODE=demo3 (default) or MODE=tdmpc2 (TD-MPC2, no
# demos, the term switched on with --learned-reward true); TERM_SOURCE=progress (default)
# or fitted. EXTRA: more train arguments, TAG: a name for them (the method becomes
# MODE@TERM_SOURCE-TAG). Each run folder gets the harness.json the harness would write, so that
# `stagegym harness report` reads it beside the sweep's runs.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
runs=${RUNS:-runs/sweeps/toy-3demos-progress/runs}
mode=${MODE:-demo3}
term=${TERM_SOURCE:-progress}
tag=${TAG:+-$TAG}
read -r -a extra <<< "${EXTRA:-}"
export TERM_SOURCE=$term
mkdir -p "$runs"
for s in "$@"; do
  name=ToyPickPlace-${mode}_${term}${tag}-s$s
  args=(--mode "$mode" --task StageGym/ToyPickPlace-v0 --seed "$s" --steps 10000
        --run-dir "$runs" --run-name "$name" --eval-every 1000 --eval-episodes 10
        --no-progress --preset cpu)
  if [ "$mode" = demo3 ]; then args+=(--num-demos 3); else args+=(--learned-reward true); fi
  args+=(--save-video false --device cpu --threads 1 --checkpoint-every 1000 "${extra[@]}")
  python "$here/progress_term.py" "${args[@]}"
  python - "$runs/$name" "$s" "$mode@$term$tag" "${args[@]}" <<'PY'
import json, sys
folder, seed, method, *args = sys.argv[1:]
meta = {"method": method, "task": "StageGym/ToyPickPlace-v0", "seed": int(seed),
        "budget": 10000, "eval_every": 1000, "eval_episodes": 10,
        "command": ["python", "progress_term.py", *args]}
open(f"{folder}/harness.json", "w").write(json.dumps(meta, indent=2))
PY
done
