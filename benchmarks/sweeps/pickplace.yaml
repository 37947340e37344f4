# Issue 12's simulator sweep: DEMO3 against TD-MPC2, MoDem and SAC with demos on Meta-World
# PickPlace (5 demos) and ManiSkill PickPlace (100 demos), state observations, 3 seeds, 20k
# interactions, the CPU-sized agent of toy.yaml. Not yet run to the end: at ~4 min per 1,000
# interactions per DEMO3 run on one core (toy figures; the simulators add their step cost),
# the 24 runs need about 16 core-hours; a rerun resumes whatever has been done.
# demo3 and modem anneal linearly over the simulator's horizon (the default: 20k Meta-World,
# 30k ManiSkill); @paper is the paper's alpha0 = 5e-5 (the default until session 8: seed 1
# of both on Meta-World ran under it first). @narrow searches 0.05 around the prior's trajectory
# instead of 0.5 (session 9's probe of the default's seed-1 checkpoints at 9k-11k: the planner
# at 0.0 with 0.5, 0.4 / 0.2 with 0.05, beside a BC policy at 0.3;
# benchmarks/results/pickplace-issue12/probe_prior_std.txt).
# Run: stagegym harness run --spec benchmarks/sweeps/pickplace.yaml --report
# (seed by seed for early readable reports: --tasks MetaWorldPickPlace --seeds 1, then 2-3;
# checkpoints every 1,000 interactions, so a run ended with its session loses little)
methods: [demo3, tdmpc2, modem, sac+demos, demo3@paper, modem@paper, demo3@narrow, modem@narrow]
tasks: [MetaWorldPickPlace, PickPlace]
seeds: 1-3
steps: 20000
eval_every: 2000
eval_episodes: 10
jobs: 2
sweep_dir: runs/sweeps/pickplace
extra_args:
  demo3: >-
    --obs state --model-size 1M --latent-dim 128 --mlp-dim 128 --enc-dim 256
    --num-samples 128 --iterations 3 --num-elites 16 --num-pi-trajs 8 --batch-size 128
    --bc-steps 4000 --bc-eval-every 1000 --save-video false --device cpu --threads 1
    --checkpoint-every 1000
  modem: >-
    --obs state --model-size 1M --latent-dim 128 --mlp-dim 128 --enc-dim 256
    --num-samples 128 --iterations 3 --num-elites 16 --num-pi-trajs 8 --batch-size 128
    --bc-steps 4000 --bc-eval-every 1000 --save-video false --device cpu --threads 1
    --checkpoint-every 1000
  tdmpc2: >-
    --obs state --model-size 1M --latent-dim 128 --mlp-dim 128 --enc-dim 256
    --num-samples 128 --iterations 3 --num-elites 16 --num-pi-trajs 8 --batch-size 128
    --save-video false --device cpu --threads 1
    --checkpoint-every 1000
  sac+demos: --obs state --learning-starts 500
  demo3@paper: --anneal-steps 0
  modem@paper: --anneal-steps 0
  demo3@narrow: --mppi-prior-std 0.05
  modem@narrow: --mppi-prior-std 0.05
