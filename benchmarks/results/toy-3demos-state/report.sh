#!/usr/bin/env bash
# The harness report of the sweep's committed runs and its variants (curves/<run>/ with a
# harness.json, e.g. demo3@lent): the planned runs restored into a scratch
# sweep (rewritten), the variants placed beside them, then `stagegym harness report`;
# summary.md / summary.csv / success_ToyPickPlace.png land here.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
sweep=runs/sweeps/toy-3demos-report
rm -rf "$sweep"
stagegym harness restore "$here/curves" --spec benchmarks/sweeps/toy-3demos.yaml \
  --sweep-dir "$sweep" 2> /dev/null > /dev/null
for run in "$here"/curves/*/; do
  [ -f "$run/harness.json" ] || continue  # a planned run: restored
  mkdir -p "$sweep/runs/$(basename "$run")"
  cp "$run/results.json" "$run/harness.json" "$sweep/runs/$(basename "$run")/"
done
stagegym harness report "$sweep" --width 150 > /dev/null
cp "$sweep"/summary.{csv,md} "$sweep"/success_ToyPickPlace.png "$here/"
