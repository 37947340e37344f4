# Issue 12's annealing experiment on the built-in task: toy.yaml's DEMO3 with the public
# DEMO3 code's linear annealing over 5k interactions (its robosuite value), P(BC acts) =
# (5000 - t) / 5000, instead of the paper's alpha0 = 5e-5 (P(plan) = 0.5 at 10k).
# Run: stagegym harness run --spec benchmarks/sweeps/toy-anneal5k.yaml --report
# Kept as the record of how ToyPickPlace-demo3-s* were made (session 7, as demo3@anneal5k);
# since session 8 linear annealing over 5k is the default on this task, and toy.yaml's demo3
# is the same configuration.
# (resumes: a rerun skips complete runs and continues the others from their checkpoints)
methods: [demo3]
tasks: [ToyPickPlace]
seeds: 1-3
steps: 10000
eval_every: 1000
eval_episodes: 10
jobs: 3
sweep_dir: runs/sweeps/toy-anneal5k
extra_args:
  # a CPU-sized world model and planner (the defaults are the paper's 5M model, 512 x 6 MPPI):
  # latent 128 and a 256-wide state encoder are what BC needs here (64/64 clones at 0-10 %),
  # 128-wide MLPs keep an update near 90 ms on one core
  demo3: >-
    --obs state --model-size 1M --latent-dim 128 --mlp-dim 128 --enc-dim 256
    --num-samples 128 --iterations 3 --num-elites 16 --num-pi-trajs 8 --batch-size 128
    --bc-steps 4000 --bc-eval-every 1000 --save-video false --device cpu --threads 1
    --anneal-steps 5000
