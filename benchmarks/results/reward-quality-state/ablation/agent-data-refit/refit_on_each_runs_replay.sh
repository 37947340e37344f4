#!/bin/bash
# The 3-demo sweep's DEMO3 discriminators (the config of its DEMO3 seed 1) refitted alone on
# the first E replay episodes of each run of that sweep, whatever method collected them:
#   bash refit_on_each_runs_replay.sh SWEEP_RUNS "demo3 modem tdmpc2 tdmpc2_dense"
# (from the repository root; SWEEP_RUNS is the sweep's runs/ folder). One line per run, E and
# initialisation, as refit_run_discriminators.py prints it.
runs=$1
script=benchmarks/results/reward-quality-state/ablation/agent-data-refit/refit_run_discriminators.py
work=$(mktemp -d)
for method in $2; do
  for seed in 1 2 3 4 5; do
    dir=$work/$method-s$seed
    mkdir -p "$dir"
    cp "$runs/ToyPickPlace-demo3-s1/config.json" "$dir/"
    ln -s "$(realpath "$runs/ToyPickPlace-$method-s$seed/episodes")" "$dir/episodes"
    for episodes in 30 100; do
      PYTHONPATH=. OMP_NUM_THREADS=1 python "$script" "$dir" $episodes 2000 plain 2>/dev/null |
        sed "s/^/$method s$seed /"
    done
  done
done
rm -rf "$work"
