#!/usr/bin/env bash
# The harness report of the fixed-term runs beside the 3-demo sweep's committed runs: the
# sweep's curves restored into a scratch sweep (rewritten), each finished fixed-term run's results.json
# and harness.json copied next to them, then `stagegym harness report`; the report and each
# run's eval.csv / reward.csv / results.json / config.json land here.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
runs=${RUNS:-runs/sweeps/toy-3demos-progress/runs}
sweep=runs/sweeps/toy-3demos-fixed-term
rm -rf "$sweep"
stagegym harness restore "$here/../curves" --spec benchmarks/sweeps/toy-3demos.yaml \
  --sweep-dir "$sweep" > /dev/null
for run in "$runs"/*/; do
  name=$(basename "$run")
  [ -f "$run/harness.json" ] || continue  # still running
  mkdir -p "$sweep/runs/$name" "$here/curves/$name"
  cp "$run/results.json" "$run/harness.json" "$sweep/runs/$name/"
  cp "$run"/{eval.csv,reward.csv,results.json,config.json} "$here/curves/$name/"
done
stagegym harness report "$sweep" --width 150
cp "$sweep"/summary.{csv,md} "$sweep"/success_ToyPickPlace.png "$here/"
