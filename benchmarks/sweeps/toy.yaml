# The issue-12 sweep on the built-in task: DEMO3 against TD-MPC2, MoDem, SAC and SAC with the
# demos in its replay buffer, 3 seeds, state observations, 10 shipped demos, 10k interactions.
# Run: stagegym harness run --spec benchmarks/sweeps/toy.yaml --report
# demo3 and modem run the default schedule, whose linear annealing over 5k interactions on
# this task (the public code's robosuite horizon) was measured here first as demo3@anneal5k.
# The @... variants are issue 12's ablations: paper, the paper's annealing alpha0 = 5e-5 (the
# default until session 8); window10, on the paper's annealing, discriminator positives only
# the 10 states before their episode passes the stage; narrow, MPPI's initial std around the
# prior's trajectory 0.05 instead of this task's 0.5 (the simulators' default since session 10,
# measured on Meta-World in pickplace.yaml; 0.05 was every task's default for session 11's
# runs, which `stagegym harness rename` then labelled @narrow); pess2, MPPI's pessimistic score
# as the minimum of 2 random Q members instead of all 5 (the cost of TD-MPC2's mean of 2).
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
  # a CPU-sized world model and planner (the defaults are the paper's 5M model, 512 x 6 MPPI):
  # latent 128 and a 256-wide state encoder are what BC needs here (64/64 clones at 0-10 %),
  # 128-wide MLPs keep an update near 90 ms on one core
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
  sac: --obs state --learning-starts 500
  sac+demos: --obs state --learning-starts 500
  demo3@narrow: --mppi-prior-std 0.05
  modem@narrow: --mppi-prior-std 0.05
  demo3@paper: --anneal-steps 0
  modem@paper: --anneal-steps 0
  demo3@window10: --anneal-steps 0 --disc-window 10
  demo3@pess2: --mppi-pessimism-members 2
