# The 3-stage built-in task: DEMO3 against MoDem and TD-MPC2, and DEMO3 at 1 and 2 stages
# (the paper's reward-granularity ablation: `--stages`, the demos' stage rewards replayed at
# it); state observations, the `cpu` preset, 5 of the shipped demos, 3 seeds, 10k
# (a run takes about half an hour of one core; a rerun resumes, and `--steps` extends them).
# Run: stagegym harness run --spec benchmarks/sweeps/toystack.yaml --report
methods: [demo3, modem, tdmpc2, demo3@stages1, demo3@stages2]
tasks: [ToyStack]
seeds: 1-3
steps: 10000
eval_every: 2000
eval_episodes: 10
jobs: 2
sweep_dir: runs/sweeps/toystack
extra_args:
  demo3: >-
    --preset cpu --num-demos 5 --save-video false --device cpu --threads 1
    --checkpoint-every 2000
  modem: >-
    --preset cpu --num-demos 5 --save-video false --device cpu --threads 1
    --checkpoint-every 2000
  tdmpc2: --preset cpu --save-video false --device cpu --threads 1 --checkpoint-every 2000
  demo3@stages1: --stages 1
  demo3@stages2: --stages 2
