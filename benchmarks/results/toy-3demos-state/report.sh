#!/usr/bin/env bash
# The harness report of the sweep's committed runs and variants of them: the planned runs
# restored from curves/ here into a scratch sweep ($SWEEP, rewritten), every run with a
# harness.json in VARIANTS (default: curves/ here, e.g. demo3@lent) placed beside them, then
# `stagegym harness report`; summary.md / summary.csv / success_ToyPickPlace.png land in OUT
# (default: here). Usage: report.sh [OUT VARIANTS]
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
out=${1:-$here}
variants=${2:-$here/curves}
sweep=${SWEEP:-runs/sweeps/toy-3demos-report}
rm -rf "$sweep"
stagegym harness restore "$here/curves" --spec benchmarks/sweeps/toy-3demos.yaml \
  --sweep-dir "$sweep" 2> /dev/null > /dev/null
for run in "$variants"/*/; do
  [ -f "$run/harness.json" ] || continue  # a planned run: restored
  mkdir -p "$sweep/runs/$(basename "$run")"
  cp "$run/results.json" "$run/harness.json" "$sweep/runs/$(basename "$run")/"
done
stagegym harness report "$sweep" --width 150 > /dev/null
cp "$sweep"/summary.{csv,md} "$sweep"/success_ToyPickPlace.png "$out/"
