# A CPU-sized sweep on the built-in task, to see the whole harness work: DEMO3, plain TD-MPC2
# and SAC with and without the learned reward, 3 seeds each, state observations. Measured on
# 2 cores: 15 min wall; every method at 0 % success after 3,000 steps (mean highest stage
# 0.00-0.17). `--steps 10000 --eval-every 2000` resumes the same runs (~45 min more; DEMO3
# then at 3 % [0, 10 %], the others at 0 %). Nothing here is a paper-scale result.
# Run: stagegym harness run --spec benchmarks/sweeps/toy.yaml --report
methods: [demo3, tdmpc2, sac, sac+reward]
tasks: [ToyPickPlace]
seeds: 1-3
steps: 3000
eval_every: 1000
eval_episodes: 10
jobs: 2
sweep_dir: runs/sweeps/toy
extra_args:
  # a small world model and planner (the defaults are the paper's 5M model, 512 x 6 MPPI)
  demo3: >-
    --obs state --model-size 1M --latent-dim 64 --mlp-dim 128 --enc-dim 64
    --num-samples 128 --iterations 3 --num-elites 16 --num-pi-trajs 8 --batch-size 128
    --bc-steps 1500 --bc-eval-every 500 --save-video false --device cpu
  tdmpc2: >-
    --obs state --model-size 1M --latent-dim 64 --mlp-dim 128 --enc-dim 64
    --num-samples 128 --iterations 3 --num-elites 16 --num-pi-trajs 8 --batch-size 128
    --save-video false --device cpu
  sac: --obs state --learning-starts 500
  sac+reward: --obs state --learning-starts 500
