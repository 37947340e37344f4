# The built-in task in the paper's demo-efficiency regime: 3 demos, where the demos alone do
# not carry MoDem. DEMO3 (learned stage reward) against MoDem (the same without it), TD-MPC2
# on the stage reward and TD-MPC2 on the task's own dense reward (the paper's reward
# granularity ceiling); state observations, the `cpu` preset, 5 seeds, 10k interactions.
# Run: stagegym harness run --spec benchmarks/sweeps/toy-3demos.yaml --report
# (resumes: a rerun skips complete runs and continues the others from their checkpoints)
methods: [demo3, modem, tdmpc2, tdmpc2@dense]
tasks: [ToyPickPlace]
seeds: 1-5
steps: 10000
eval_every: 1000
eval_episodes: 10
jobs: 2
sweep_dir: runs/sweeps/toy-3demos
extra_args:
  demo3: >-
    --preset cpu --num-demos 3 --save-video false --device cpu --threads 1
    --checkpoint-every 1000
  modem: >-
    --preset cpu --num-demos 3 --save-video false --device cpu --threads 1
    --checkpoint-every 1000
  tdmpc2: --preset cpu --save-video false --device cpu --threads 1 --checkpoint-every 1000
  tdmpc2@dense: --reward-mode dense
