# Issue 12's simulator sweep: DEMO3 against TD-MPC2, MoDem and SAC with demos on Meta-World
# PickPlace (5 demos) and ManiSkill PickPlace (100 demos), state observations, 3 seeds, 20k
# interactions, the CPU-sized agent of toy.yaml. Run to the end over sessions 11-16
# (benchmarks/results/pickplace-issue12/): a run takes 0.5-1.2 h of a core (3-6 h per 100k
# wall clock on the 2-core machine, BC and evaluations included; SAC with demos 1-2 h), so the
# 24 runs of the four main methods need about 20 core-hours; a rerun resumes what is done.
# demo3 and modem anneal linearly over the simulator's horizon (the default: 20k Meta-World,
# 30k ManiSkill) and search MPPI's first iteration 0.05 around the prior's trajectory (the
# simulators' default since session 10, measured here first as @narrow; session 9's probe of
# the seed-1 checkpoints at 0.5: benchmarks/results/pickplace-issue12/probe_prior_std.txt).
# @noisy is ManiSkill's DEMO3 until session 13: NLL BC and noise 0.3 on the BC policy's
# actions (now MSE and 0.05 there: benchmarks/results/pickplace-issue12/probe_bc_maniskill/;
# session 13's PickPlace run at those values, made as demo3@mse, is demo3 seed 1). @wide is
# the old 0.5; @paper the paper's alpha0 = 5e-5 (the default until session 8), run at 0.5
# too. The runs made under the old defaults carry these labels (results README). @pess2:
# MPPI's pessimistic score over 2 random Q members instead of all 5 (toy.yaml's A/B, here on
# a simulator task: it costs what TD-MPC2's mean of 2 does).
# Run: stagegym harness run --spec benchmarks/sweeps/pickplace.yaml --report
# (seed by seed for early readable reports: --tasks MetaWorldPickPlace --seeds 1, then 2-3;
# checkpoints every 1,000 interactions, so a run ended with its session loses little)
methods: [demo3, tdmpc2, modem, sac+demos, demo3@noisy, demo3@wide, modem@wide, demo3@paper, modem@paper,
          demo3@pess2]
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
  demo3@noisy: --bc-loss nll --bc-noise 0.3
  demo3@wide: --mppi-prior-std 0.5
  modem@wide: --mppi-prior-std 0.5
  demo3@paper: --anneal-steps 0 --mppi-prior-std 0.5
  modem@paper: --anneal-steps 0 --mppi-prior-std 0.5
  demo3@pess2: --mppi-pessimism-members 2
