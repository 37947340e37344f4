# The built-in pick-and-place: DEMO3 against TD-MPC2, MoDem, SAC and SAC with the demos in its
# replay buffer; state observations, the `cpu` preset, the 10 shipped demos, 3 seeds, 10k
# interactions. Results: benchmarks/results/toy-pickplace-state/.
# Variants: @paper, the paper's annealing alpha0 = 5e-5 (--anneal-steps 0); @window10, on the
# paper's annealing, discriminator positives only the 10 states before a stage transition;
# @narrow, MPPI's initial std around the prior's trajectory 0.05 (the simulators' value)
# instead of this task's 0.5; @pess2, MPPI's pessimistic score over 2 random Q members
# instead of all 5.
# Run: stagegym harness run --spec benchmarks/sweeps/toy.yaml --report
# (resumes: a rerun skips complete runs and continues the others from their checkpoints)
methods: [demo3, tdmpc2, modem, sac, sac+demos, demo3@narrow, modem@narrow, demo3@paper,
          modem@paper, demo3@window10, demo3@pess2]
tasks: [ToyPickPlace]
seeds: 1-3
steps: 10000
eval_every: 1000
eval_episodes: 10
jobs: 2
sweep_dir: runs/sweeps/toy
extra_args:
  demo3: --preset cpu --save-video false --device cpu --threads 1 --checkpoint-every 1000
  modem: --preset cpu --save-video false --device cpu --threads 1 --checkpoint-every 1000
  tdmpc2: --preset cpu --save-video false --device cpu --threads 1 --checkpoint-every 1000
  sac: --obs state --learning-starts 500
  sac+demos: --obs state --learning-starts 500
  demo3@narrow: --mppi-prior-std 0.05
  modem@narrow: --mppi-prior-std 0.05
  demo3@paper: --anneal-steps 0
  modem@paper: --anneal-steps 0
  demo3@window10: --anneal-steps 0 --disc-window 10
  demo3@pess2: --mppi-pessimism-members 2
