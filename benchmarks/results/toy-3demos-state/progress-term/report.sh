#!/usr/bin/env bash
# The harness report of the fixed-term runs beside the 3-demo sweep's committed runs: the
# sweep's curves restored into a scratch sweep (rewritten), each finished fixed-term run's
# files copied into curves/ here (eval.csv, reward.csv, results.json, config.json,
# harness.json), every run in curves/ placed next to the sweep's, then
# `stagegym harness report`; the report lands here.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
runs=${RUNS:-runs/sweeps/toy-3demos-progress/runs}
sweep=runs/sweeps/toy-3demos-fixed-term
rm -rf "$sweep"
stagegym harness restore "$here/../curves" --spec benchmarks/sweeps/toy-3demos.yaml \
  --sweep-dir "$sweep" > /dev/null
for run in "$runs"/*/; do
  [ -f "$run/harness.json" ] || continue  # still running
  mkdir -p "$here/curves/$(basename "$run")"
  cp "$run"/{eval.csv,reward.csv,results.json,config.json,harness.json} \
    "$here/curves/$(basename "$run")/"
done
for run in "$here"/curves/*/; do
  name=$(basename "$run")
  mkdir -p "$sweep/runs/$name"
  cp "$run/results.json" "$run/harness.json" "$sweep/runs/$name/"
done
stagegym harness report "$sweep" --width 150
cp "$sweep"/summary.{csv,md} "$sweep"/success_ToyPickPlace.png "$here/"
