# A CPU-sized sweep on the built-in task, to see the whole harness work in ~30 minutes on 2
# cores: DEMO3, plain TD-MPC2 and SAC with and without the learned reward, 3 seeds each,
# state observations. Run: stagegym harness run --spec benchmarks/sweeps/toy.yaml --report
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
