# DEMO3 against TD-MPC2, MoDem and SAC with demos on Meta-World PickPlace (5 demos) and
# ManiSkill PickPlace (100 demos): state observations, the `cpu` preset, 3 seeds, 20k
# interactions. Results: benchmarks/results/pickplace-state-20k/. A run takes 0.5-1.2 h of a
# CPU core; the 24 runs of the four main methods need about 20 core-hours.
# Variants: @noisy, NLL BC and noise 0.3 on the BC policy's actions (ManiSkill's default is MSE
# and 0.05); @wide, MPPI's initial std 0.5 instead of the simulators' 0.05; @paper, the
# paper's annealing alpha0 = 5e-5 (at std 0.5); @pess2, MPPI's pessimistic score over 2
# random Q members instead of all 5.
# Run: stagegym harness run --spec benchmarks/sweeps/pickplace.yaml --report
# (seed by seed for early reports: --tasks MetaWorldPickPlace --seeds 1, then 2-3; a rerun
# resumes from the checkpoints, taken every 1,000 interactions)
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
  demo3: --preset cpu --save-video false --device cpu --threads 1 --checkpoint-every 1000
  modem: --preset cpu --save-video false --device cpu --threads 1 --checkpoint-every 1000
  tdmpc2: --preset cpu --save-video false --device cpu --threads 1 --checkpoint-every 1000
  sac+demos: --obs state --learning-starts 500
  demo3@noisy: --bc-loss nll --bc-noise 0.3
  demo3@wide: --mppi-prior-std 0.5
  modem@wide: --mppi-prior-std 0.5
  demo3@paper: --anneal-steps 0 --mppi-prior-std 0.5
  modem@paper: --anneal-steps 0 --mppi-prior-std 0.5
  demo3@pess2: --mppi-pessimism-members 2
