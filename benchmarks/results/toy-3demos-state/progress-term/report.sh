#!/usr/bin/env bash
# The harness report of the fixed-term runs beside the 3-demo sweep's committed runs: each
# finished fixed-term run's files copied into curves/ here (eval.csv, reward.csv,
# results.json, config.json, harness.json), then ../report.sh with every run in curves/ here
# as its variants; the report lands here.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
runs=${RUNS:-runs/sweeps/toy-3demos-progress/runs}
for run in "$runs"/*/; do
  [ -f "$run/harness.json" ] || continue  # still running
  mkdir -p "$here/curves/$(basename "$run")"
  cp "$run"/{eval.csv,reward.csv,results.json,config.json,harness.json} \
    "$here/curves/$(basename "$run")/"
done
SWEEP=runs/sweeps/toy-3demos-fixed-term bash "$here/../report.sh" "$here" "$here/curves"
