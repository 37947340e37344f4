# A simulator task where the planner has room beyond its BC policy within a CPU budget:
# robosuite Lift (1 stage: success only, so DEMO3's learned term is the only dense signal),
# DEMO3 against MoDem, state observations, the `cpu` preset (the BC policy anneals out over
# 5k interactions on robosuite), the shipped demos, 3 seeds, 10k interactions.
# Run: stagegym harness run --spec benchmarks/sweeps/robosuite-lift.yaml --report
methods: [demo3, modem]
tasks: [RobosuiteLift]
seeds: 1-3
steps: 10000
eval_every: 2000
eval_episodes: 10
jobs: 2
sweep_dir: runs/sweeps/robosuite-lift
extra_args:
  demo3: --preset cpu --save-video false --device cpu --threads 1 --checkpoint-every 1000
  modem: --preset cpu --save-video false --device cpu --threads 1 --checkpoint-every 1000
