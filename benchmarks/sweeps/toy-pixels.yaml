# The built-in task from its two 64 px cameras and proprio (`--obs rgb`), the `cpu` preset
# otherwise: DEMO3 against MoDem, 2 seeds, 10k interactions, the shipped demos.
# Run: stagegym harness run --spec benchmarks/sweeps/toy-pixels.yaml --report
# (resumes: a rerun skips complete runs and continues the others from their checkpoints)
methods: [demo3, modem]
tasks: [ToyPickPlace]
seeds: 1-2
steps: 10000
eval_every: 2000
eval_episodes: 10
jobs: 2
sweep_dir: runs/sweeps/toy-pixels
extra_args:
  demo3: >-
    --preset cpu --obs rgb --save-video false --device cpu --threads 1 --checkpoint-every 1000
  modem: >-
    --preset cpu --obs rgb --save-video false --device cpu --threads 1 --checkpoint-every 1000
