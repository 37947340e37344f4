"""The agent's configuration: one typed dataclass, a docstring per field.

Defaults follow the DEMO3 paper's appendix (hyperparameter table) and TD-MPC2 where the
paper defers to it. ``mode`` picks the paper's variants: ``"demo3"`` (everything on),
``"tdmpc2"`` (no learned reward, no pretraining, no demo oversampling) and ``"modem"``
(pretraining + oversampling, no learned reward); the three switches can also be set one by one.
``preset`` sets the size and budget (``smoke``, ``cpu``, ``paper``: see ``SIZE_PRESETS``);
a field given explicitly wins over it.

Example:
    >>> cfg = Demo3Config(task="StageGym/ToyPickPlace-v0", mode="tdmpc2")
    >>> cfg.learned_reward, cfg.pretrain, cfg.demo_oversampling
    (False, False, False)
    >>> Demo3Config(task="ToyPickPlace", model_size="1M").latent_dim
    128
    >>> cfg = Demo3Config(task="ToyPickPlace", mode="modem")
    >>> cfg.seed_policy, cfg.seed_steps, cfg.seed_burst, cfg.learned_reward
    ('bc', 1000, True, False)
    >>> Demo3Config(task="ToyPickPlace", mode="tdmpc2", schedule="paper").seed_policy
    'random'
    >>> cfg = Demo3Config(task="ToyPickPlace", preset="cpu", batch_size=256)
    >>> cfg.obs, cfg.mlp_dim, cfg.num_samples, cfg.bc_steps, cfg.batch_size
    ('state', 128, 128, 4000, 256)
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from stagegym.dataclass_cli import dataclass_from_dict
from stagegym.reward.config import ACTIVATIONS
from stagegym.reward.stages import TARGETS, check_beta

__all__ = [
    "ANNEAL_STEPS",
    "BC_LOSS",
    "BC_NOISE",
    "MODEL_SIZES",
    "PRIOR_STD",
    "RESUMABLE_FIELDS",
    "SCHEDULES",
    "SIZE_PRESETS",
    "Demo3Config",
    "horizon_discount",
    "task_anneal_steps",
    "task_prior_std",
]

#: model presets (TD-MPC2's sizes): latent, MLP and encoder widths
MODEL_SIZES: dict[str, dict[str, int]] = {
    "1M": {"latent_dim": 128, "mlp_dim": 384, "enc_dim": 256, "num_channels": 32},
    "5M": {"latent_dim": 512, "mlp_dim": 512, "enc_dim": 256, "num_channels": 32},
}

#: size and budget presets (``Demo3Config.preset``): values of the fields left at ``None``
#: (the widths at 0). A preset leaves out what it takes from ``paper``, and the widths
#: ``model_size`` gives; ``paper`` holds the paper's (and TD-MPC2's) sizes.
#:
#: - ``smoke``: the tests' tiny agent (widths 32-64, 2 Q members, 16 samples x 2 MPPI
#:   iterations, batch 16), 50 BC steps, 100 seeding steps so that updates run, 1 evaluation
#:   episode: ``--steps 300`` on ToyPickPlace takes about 30 s of one CPU core, imports
#:   included.
#: - ``cpu``: the agent of ``make run`` and ``benchmarks/sweeps/toy.yaml`` (state
#:   observations, the 1M model at latent 128, 128-wide MLPs, a 256-wide encoder, 128
#:   samples x 3 iterations, 16 elites, 8 prior trajectories, batch 128, 4,000 BC steps):
#:   about 10 h per 100k interactions on one CPU core (``benchmarks/results/toy-pickplace-state``),
#:   ``make run``'s 6,000 interactions in about 25 min on 2 cores.
#: - ``paper``: pixels, the 5M model, 512 samples x 6 iterations, 64 elites, 24 prior
#:   trajectories, batch 256, 20,000 BC steps: the paper's 100k-1M interactions are GPU jobs.
SIZE_PRESETS: dict[str, dict[str, Any]] = {
    "paper": {"obs": "rgb", "model_size": "5M", "num_q": 5, "num_samples": 512, "iterations": 6,
              "num_elites": 64, "num_pi_trajs": 24, "batch_size": 256, "bc_steps": 20_000,
              "bc_eval_every": 2_000, "eval_episodes": 10},
    "cpu": {"obs": "state", "model_size": "1M", "latent_dim": 128, "mlp_dim": 128,
            "enc_dim": 256, "num_samples": 128, "iterations": 3, "num_elites": 16,
            "num_pi_trajs": 8, "batch_size": 128, "bc_steps": 4_000, "bc_eval_every": 1_000},
    "smoke": {"obs": "state", "model_size": "1M", "latent_dim": 32, "mlp_dim": 64,
              "enc_dim": 32, "num_q": 2, "num_samples": 16, "iterations": 2, "num_elites": 4,
              "num_pi_trajs": 4, "batch_size": 16, "bc_steps": 50, "bc_eval_every": 50,
              "seed_steps": 100, "eval_episodes": 1},
}  # fmt: skip

#: phase-2 schedule presets (``Demo3Config.schedule``): values of the switches left at None.
#: ``seed_steps`` applies to BC-policy seeding; random seeding (no pretraining) always uses
#: TD-MPC2's max(1000, 5 episodes) = 1000 steps with a burst, as the paper's TD-MPC2 does,
#: and TD-MPC2's own planner (the ``mppi_*`` remedies are for demo-derived data).
SCHEDULES: dict[str, dict[str, Any]] = {
    "stagegym": {"seed_steps": 1000, "seed_burst": True, "alpha0": 5e-5, "anneal_steps": "task",
                 "pi_bc_coef": 1.0,
                 "disc_gate": 500, "disc_balanced": True, "disc_encoder_grad": False,
                 "disc_input": "obs", "disc_target": "progress", "disc_dim": 64,
                 "disc_layers": 2, "disc_activation": "relu",
                 "bc_loss": "task", "mppi_prior_init": True, "bc_noise": "task",
                 "mppi_eval_mean": True, "mppi_bc_anchor": True, "mppi_pessimism": True},
    "paper": {"seed_steps": 0, "seed_burst": False, "alpha0": 5e-5, "anneal_steps": 0,
              "pi_bc_coef": 0.0,
              "disc_gate": 0, "disc_balanced": False, "disc_encoder_grad": True,
              "disc_input": "latent", "disc_target": "max_stage", "disc_dim": 32,
              "disc_layers": 1, "disc_activation": "sigmoid",
              "bc_loss": "nll", "mppi_prior_init": False, "bc_noise": 0.0, "mppi_eval_mean": False,
              "mppi_bc_anchor": False, "mppi_pessimism": False},
    "public": {"seed_steps": 16_000, "seed_burst": True, "alpha0": 5e-5, "anneal_steps": "task",
               "pi_bc_coef": 0.0,
               "disc_gate": 0, "disc_balanced": True, "disc_encoder_grad": False,
               "disc_input": "latent", "disc_target": "max_stage", "disc_dim": 32,
               "disc_layers": 1, "disc_activation": "sigmoid",
               "bc_loss": "mse", "mppi_prior_init": False, "bc_noise": 0.0, "mppi_eval_mean": False,
              "mppi_bc_anchor": False, "mppi_pessimism": False},
}  # fmt: skip
#: linear annealing horizons by simulator (``SCHEDULES[...]["anneal_steps"] == "task"``): the
#: public DEMO3 code's 30k ManiSkill, 20k Meta-World and 5k robosuite; 5k on the built-in task,
#: measured there (``Demo3Config.anneal_steps``); Gymnasium-Robotics, unmeasured, takes
#: Meta-World's (single-arm tabletop tasks of 100-280 steps).
ANNEAL_STEPS: dict[str, int] = {
    "maniskill": 30_000,
    "metaworld": 20_000,
    "robosuite": 5_000,
    "builtin": 5_000,
    "robotics": 20_000,
}
#: MPPI's initial std around the policy prior's trajectory by simulator
#: (``Demo3Config.mppi_prior_std``), measured on MetaWorldPickPlace and ToyPickPlace; the
#: other simulators, unmeasured, take Meta-World's (their models, like Meta-World's, stay
#: young for many thousands of interactions on 4-8-D actions)
PRIOR_STD: dict[str, float] = {
    "maniskill": 0.05,
    "metaworld": 0.05,
    "robosuite": 0.05,
    "builtin": 0.5,
    "robotics": 0.05,
}
#: std of the noise on the BC policy's actions in phase 2 by simulator (``Demo3Config.bc_noise``
#: when ``SCHEDULES[...]["bc_noise"] == "task"``): 0.3, which the schedule was built with on
#: ToyPickPlace (``docs/demo3-schedule.md``, R4) and has run with on Meta-World, whose
#: demo actions spread 0.2-0.55 per dimension; ManiSkill's motion-planned arm actions spread
#: 0.01-0.07, and there 0.3 wipes out the BC policy (PickPlace, session 13: it grasps in 0 of
#: 10 episodes at 0.3, 4 at 0.1, 7 without noise; 16 of 30 at 0.05, 17 at 0.03), so it takes
#: 0.05, the planner's search width there. robosuite and Gymnasium-Robotics, unmeasured, keep 0.3.
BC_NOISE: dict[str, float] = {
    "maniskill": 0.05,
    "metaworld": 0.3,
    "robosuite": 0.3,
    "builtin": 0.3,
    "robotics": 0.3,
}
#: phase 1's loss by simulator (``Demo3Config.bc_loss`` when ``SCHEDULES[...]["bc_loss"] ==
#: "task"``): NLL, measured on ToyPickPlace's 10 demos (0.25 success where MSE overfit to
#: 0.05-0.10, ``docs/demo3-schedule.md``), and MSE on ManiSkill, measured on PickPlace's
#: 100 demos (the BC policy grasps in 7 of 10 episodes against NLL's 3: a saturated +-1
#: gripper dominates the tanh likelihood, and the arm's actions are a few hundredths). The
#: other simulators, unmeasured, keep NLL.
BC_LOSS: dict[str, str] = {
    "maniskill": "mse",
    "metaworld": "nll",
    "robosuite": "nll",
    "builtin": "nll",
    "robotics": "nll",
}
#: the fields a ``--resume`` may change (budget, logging, hardware, and ``preset``, whose
#: values are compared field by field); every other field is the run's identity, which a
#: resume must repeat (``stagegym.training.check_same_run``)
RESUMABLE_FIELDS = frozenset({"steps", "eval_every", "eval_episodes", "checkpoint_every",
                              "save_video", "device", "bf16", "threads", "run_dir", "run_name",
                              "extra", "preset"})  # fmt: skip
#: the switches a preset may set to ``"task"``: their value is then the task's simulator's
_BY_SIMULATOR: dict[str, dict[str, Any]] = {"bc_loss": BC_LOSS, "bc_noise": BC_NOISE}
#: the switches ``schedule`` fills (besides the seeding ones)
_SWITCHES = ("alpha0", "pi_bc_coef", "disc_gate", "disc_balanced", "disc_encoder_grad",
             "disc_input", "disc_target", "disc_dim", "disc_layers", "disc_activation",
             "bc_loss", "bc_noise",
             "mppi_prior_init", "mppi_eval_mean", "mppi_bc_anchor", "mppi_pessimism")  # fmt: skip
#: TD-MPC2's discount rule (its ``config.yaml``: discount_denom, discount_min, discount_max)
DISCOUNT_DENOM, DISCOUNT_MIN, DISCOUNT_MAX = 5, 0.95, 0.995
#: TD-MPC2's random seeding: max(1000, 5 episodes of 100 steps)
RANDOM_SEED_STEPS = 1000


def _simulator(task: str) -> str:
    """The backend of ``task`` (a registered id, bare or full), the key of the tables above."""
    from stagegym.specs import get_spec

    return get_spec(task).backend


def task_anneal_steps(task: str) -> int:
    """The linear annealing horizon of ``task``'s simulator (``ANNEAL_STEPS``); an unknown id
    raises :class:`stagegym.UnknownTaskError` with suggestions.

    Example:
        >>> task_anneal_steps("MetaWorldPickPlace"), task_anneal_steps("StageGym/PickPlace-v0")
        (20000, 30000)
    """
    return ANNEAL_STEPS[_simulator(task)]


def task_prior_std(task: str) -> float:
    """MPPI's initial std around the prior's trajectory on ``task``'s simulator
    (``PRIOR_STD``); an unknown id raises :class:`stagegym.UnknownTaskError`.

    Example:
        >>> task_prior_std("MetaWorldPickPlace"), task_prior_std("ToyPickPlace")
        (0.05, 0.5)
    """
    return PRIOR_STD[_simulator(task)]


def horizon_discount(episode_length: int) -> float:
    """TD-MPC2's discount for episodes of ``episode_length`` steps: longer episodes look
    further ahead, ``(T / 5 - 1) / (T / 5)`` clipped to [0.95, 0.995].

    Example:
        >>> horizon_discount(100), round(horizon_discount(280), 4), horizon_discount(10_000)
        (0.95, 0.9821, 0.995)
    """
    frac = episode_length / DISCOUNT_DENOM
    return min(max((frac - 1) / frac, DISCOUNT_MIN), DISCOUNT_MAX)


_MODES = {
    "demo3": (True, True, True),
    "tdmpc2": (False, False, False),
    "modem": (False, True, True),
}


@dataclass
class Demo3Config:
    """Everything a DEMO3 run depends on; saved next to every checkpoint."""

    task: str = "StageGym/PickPlace-v0"
    """StageGym task id."""
    mode: str = "demo3"
    """Variant preset: ``demo3``, ``tdmpc2`` or ``modem`` (sets the three switches below)."""
    preset: str = "paper"
    """Size and budget preset (``SIZE_PRESETS``), filling the observation, model, planner,
    batch and BC fields left at ``None``: ``smoke`` (a tiny agent, about 30 s), ``cpu`` (the
    ``make run`` agent: state observations, a small model and planner, about 10 h per 100k
    interactions on a CPU core) or ``paper`` (the paper's sizes, a GPU job). Flags given
    explicitly win over it; it is independent of ``mode`` and ``schedule``."""
    learned_reward: bool | None = None
    """Train stage discriminators and predict the dense reward (None: from ``mode``)."""
    pretrain: bool | None = None
    """Phase 1 behavioural cloning before interaction (None: from ``mode``)."""
    demo_oversampling: bool | None = None
    """Draw ``demo_ratio`` of each batch from the demos (None: from ``mode``)."""
    seed: int = 1
    """Seeds torch, numpy, the env and the buffers."""
    steps: int = 100_000
    """The interaction budget: environment (agent) steps of phase 2. Phase 1, BC on the demos
    (``bc_steps`` gradient steps, no interaction), runs before it."""
    demos: str | None = None
    """Demo source: a file or a task id (``None``: the task's shipped demos)."""
    num_demos: int | None = None
    """Use only the first ``num_demos`` episodes (``None``: the paper's count)."""
    obs: str | None = None
    """``rgb`` (cameras + proprio) or ``state`` (privileged state vector, for fast checks);
    ``None``: from ``preset`` (``paper``: ``rgb``)."""
    stages: int | None = None
    """The task's stage granularity where it has one (``StageGym/ToyStack-v0``: 1, 2 or 3;
    the demos' stage rewards are replayed at it); ``None``: the task's own."""
    reward_mode: str = "stages"
    """What the agent learns from: ``stages`` or ``dense``, the simulator's own dense reward
    (the paper's reward-granularity ceiling; ``mode="tdmpc2"`` only)."""
    image_size: int | None = None
    """Image size override (``None``: the task's)."""
    model_size: str | None = None
    """``1M`` or ``5M`` (TD-MPC2 presets); ``None``: from ``preset`` (``paper``: ``5M``)."""
    latent_dim: int = 0
    """Latent size (0: from ``model_size``)."""
    mlp_dim: int = 0
    """Hidden width of dynamics, reward, Q and policy MLPs (0: from ``model_size``)."""
    enc_dim: int = 0
    """Hidden width of the vector-observation encoders (0: from ``model_size``)."""
    num_channels: int = 0
    """Conv channels of the pixel encoder (0: from ``model_size``)."""
    simnorm_dim: int = 8
    """Group size of SimNorm."""
    num_q: int | None = None
    """Q-ensemble size (``None``: from ``preset``; ``paper``: 5)."""
    dropout: float = 0.01
    """Dropout in the first Q layer."""
    num_bins: int = 101
    """Two-hot bins for reward and value."""
    vmin: float = -10.0
    """Lower end of the two-hot support (symlog space)."""
    vmax: float = 10.0
    """Upper end of the two-hot support (symlog space)."""
    horizon: int = 3
    """Planning and model-rollout horizon H."""
    iterations: int | None = None
    """MPPI iterations per step (``None``: from ``preset``; ``paper``: 6)."""
    num_samples: int | None = None
    """MPPI action sequences per iteration (``None``: from ``preset``; ``paper``: 512)."""
    num_elites: int | None = None
    """Elite sequences kept per MPPI iteration (``None``: from ``preset``; ``paper``: 64)."""
    num_pi_trajs: int | None = None
    """Sequences proposed by the policy prior per MPPI iteration (``None``: from ``preset``;
    ``paper``: 24)."""
    min_std: float = 0.05
    """Lower bound of the MPPI standard deviation."""
    max_std: float = 2.0
    """Initial MPPI standard deviation."""
    mppi_prior_init: bool | None = None
    """Start MPPI's Gaussian at the policy prior's trajectory (the last plan's where it
    continues one and no BC anchor is set) with std ``mppi_prior_std``, instead of at 0 with
    ``max_std`` (TD-MPC2).
    A model trained on demo-like data overrates far-off Gaussian samples it has never seen
    (measured: the planner at 0 % beside a 40 % prior); ``None``: from ``schedule``."""
    mppi_eval_mean: bool | None = None
    """In evaluation, act with the first action of MPPI's score-weighted mean instead of an
    elite drawn by score (TD-MPC2 draws one in both); training still draws, with noise, to
    explore. ``None``: from ``schedule``."""
    mppi_bc_anchor: bool | None = None
    """With ``mppi_prior_init`` and a BC policy: centre MPPI's first action on the frozen
    BC policy's action for the real observation (the rest of the trajectory on the prior's),
    so that a planner whose model cannot rank actions yet acts like BC instead of worse, and
    moves away from it where the model's values say so. ``None``: from ``schedule``."""
    mppi_pessimism: bool | None = None
    """Score MPPI's trajectories with the minimum over Q-ensemble members (all of them, or
    ``mppi_pessimism_members``) instead of the mean of two random ones (TD-MPC2): pessimism
    where the members disagree, i.e. on actions unlike the data. ``None``: from ``schedule``."""
    mppi_pessimism_members: int = 0
    """With ``mppi_pessimism``: the minimum over this many ensemble members drawn at random
    per planning step; 0: over all ``num_q``. The score's terminal Q costs one head per
    member (all 5: 2.2 ms, 3 % of an env step of the CPU sweep's agent on one core); 2 costs
    what TD-MPC2's mean of two does; it learned about as well on ToyPickPlace (3 seeds, level
    over the run; ``benchmarks/results/toy-pickplace-state/pessimism/``) and MetaWorldPickPlace (3
    seeds), worse on ManiSkill PickPlace (1 seed; ``benchmarks/results/pickplace-state-20k/``)."""
    mppi_prior_std: float | None = None
    """Initial MPPI std around the prior's trajectory (with ``mppi_prior_init``); the elites'
    spread sets it from the second iteration on (within ``min_std``, ``max_std``). ``None``:
    the task's simulator's (``PRIOR_STD``): 0.05 on the simulators, 0.5 on the built-in task,
    both by measurement (``benchmarks/results/toy-pickplace-state``,
    ``pickplace-state-20k``): on MetaWorldPickPlace (seed 1,
    20k interactions) the planner at 0.05 stays level with its BC policy (0.2-0.4 against
    0.3 at every evaluation) where at 0.5 (the default until session 10, the ``@wide`` sweep
    variants) it scores 0.0-0.1 for 12k interactions; on ToyPickPlace (3 seeds) 0.5 reaches
    0.97 success at 10k against 0.87 at 0.05 (``@narrow``). A young model ranks actions only
    near its data, so a wide search finds actions it overrates; the 2-D toy's model is
    accurate within a few thousand interactions, and there the wider search pays."""
    bc_noise: float | None = None
    """Std of Gaussian noise added to the frozen BC policy's actions in phase 2 (seeding and
    annealing), so that Q sees actions beside the BC ones and can rank them (deterministic
    BC data alone teaches it V(s), not Q(s, a)); ``None``: from ``schedule``, whose
    ``stagegym`` preset takes the simulator's (``BC_NOISE``: 0.05 on ManiSkill, where the
    demos' arm actions are a few hundredths, 0.3 elsewhere)."""
    temperature: float = 0.5
    """MPPI softmax temperature."""
    log_std_min: float = -10.0
    """Policy prior: lower bound of the log std."""
    log_std_max: float = 2.0
    """Policy prior: upper bound of the log std."""
    entropy_coef: float = 1e-4
    """Policy prior entropy coefficient."""
    batch_size: int | None = None
    """Batch size of every update (``None``: from ``preset``; ``paper``: 256)."""
    buffer_size: int = 300_000
    """Replay capacity (transitions)."""
    lr: float = 3e-4
    """Learning rate of the world model and policy."""
    enc_lr_scale: float = 1 / 3
    """Encoder learning rate as a fraction of ``lr`` (1e-4 with ``lr=3e-4``)."""
    grad_clip_norm: float = 20.0
    """Gradient clipping."""
    rho: float = 0.5
    """Temporal weight of later horizon steps in the losses."""
    consistency_coef: float = 20.0
    """Joint-embedding (latent consistency) loss weight."""
    reward_coef: float = 0.1
    """Reward prediction loss weight."""
    value_coef: float = 0.1
    """Value prediction loss weight."""
    tau: float = 0.01
    """Target-Q polyak rate (momentum 0.99)."""
    discount: float = 0.0
    """Discount; 0: TD-MPC2's rule from the task's episode length T (its horizon),
    ``clip((T / 5 - 1) / (T / 5), 0.95, 0.995)``: 0.95 for 100 steps, 0.982 for 280 (see
    ``horizon_discount``)."""
    utd: float = 1.0
    """Updates per environment step."""
    schedule: str = "stagegym"
    """Phase-2 schedule preset that fills the schedule switches left at ``None`` below:
    ``stagegym`` (the default, chosen by measurement on ToyPickPlace: BC-policy seeding
    and a world-model burst, linear annealing over the task's simulator's horizon, the
    policy prior's BC term, the learned term gated, balanced discriminator batches),
    ``paper`` (Algorithm 1 as written: no seeding, alpha0 = 5e-5, live learned term, the
    world-model batch for the discriminators) or ``public`` (the public DEMO3 code: 16k
    BC-policy seeding steps + a burst, its linear annealing, balanced discriminator batches,
    MSE BC; its UTD 0.25 and 100k BC iterations are the ``utd`` and ``bc_steps`` flags). See
    ``SCHEDULES``."""
    seed_steps: int | None = None
    """Seeding interactions before the first update (``None``: from ``preset`` where it sets
    them, ``smoke`` does, else from ``schedule``; with ``tdmpc2``'s random seeding TD-MPC2's
    max(1000, 5 episodes))."""
    seed_policy: str | None = None
    """Who acts while seeding: ``bc`` (the frozen BC policy, MoDem and the public DEMO3
    code) or ``random`` (uniform actions, TD-MPC2); ``None``: ``bc`` with ``pretrain``."""
    seed_burst: bool | None = None
    """Run ``seed_steps * utd`` updates in one burst when seeding ends, so that the world
    model has trained on the seed data before the planner acts (TD-MPC2, MoDem, public
    DEMO3); ``None``: from ``schedule``."""
    demo_ratio: float = 0.5
    """Fraction of each batch from the demos (with ``demo_oversampling``)."""
    beta: float = 1 / 3
    """Scale of the learned reward term (<= 1/3)."""
    disc_dim: int | None = None
    """Hidden width of each stage discriminator; ``None``: from ``schedule``."""
    disc_layers: int | None = None
    """Hidden layers of each stage discriminator; ``None``: from ``schedule``."""
    disc_activation: str | None = None
    """The discriminators' hidden activation (``relu``, ``sigmoid``, ``elu``); ``None``: from
    ``schedule``."""
    disc_input: str | None = None
    """What the discriminators read: ``obs`` (the observations through their own
    :class:`stagegym.reward.StageEncoder`) or ``latent`` (the world model's, the paper's);
    ``None``: from ``schedule``."""
    disc_target: str | None = None
    """The discriminators' targets (:func:`stagegym.reward.stage_targets`): ``progress`` or
    ``max_stage`` (the paper's); ``None``: from ``schedule``."""
    disc_progress_discount: float = 0.9
    """Per-step discount of the ``progress`` targets towards the next stage."""
    reward_quality_episodes: int = 10
    """Held-out expert rollouts per random-action rate that every evaluation scores the
    learned reward on (:mod:`stagegym.reward.quality`; 0: none)."""
    disc_lr: float = 3e-4
    """Discriminator learning rate."""
    alpha0: float | None = None
    """Annealing: P(plan) = min(1, alpha0 * t) at interaction t, else the frozen BC policy
    acts (the paper: 5e-5). Used when ``anneal_steps`` resolves to 0; given explicitly (and
    ``anneal_steps`` left at ``None``) it is the rule. ``None``: from ``schedule``."""
    anneal_steps: int | None = None
    """Linear annealing horizon T, the public code's P(BC) = (T - t) / T, i.e. ``alpha0`` =
    1 / T; 0: the ``alpha0`` rule. ``None``: 0 without ``pretrain``, else from ``schedule``:
    ``stagegym`` and ``public`` take the task's simulator's horizon (``ANNEAL_STEPS``: 30k
    ManiSkill, 20k Meta-World, 5k robosuite and the built-in task), ``paper`` 0 (alpha0 =
    5e-5). Chosen by measurement on ToyPickPlace (state, 10 demos, 3 seeds, 10k
    interactions): T = 5000 gives 0.97 [0.90, 1.00] success at 10k against 0.73 [0.60, 0.90]
    with alpha0 = 5e-5, which still lets BC take half the actions at 10k
    (``benchmarks/results/toy-pickplace-state``)."""
    pi_bc_coef: float | None = None
    """Weight of a behaviour-cloning term (squared error of the prior's mean action) on the
    demo part of every policy-prior update. Without it the prior forgets BC within a few
    hundred updates while Q cannot yet rank actions (measured: prior success 0.5 -> 0.0),
    and the planner's 24 prior trajectories are then no help. ``None``: from ``schedule``."""
    pi_bc_encoder: bool = True
    """Let the ``pi_bc_coef`` term train the encoder too (on the demo rows' latents), so that
    the world-model losses do not overwrite the features BC found."""
    disc_gate: int | None = None
    """Discriminator updates before the learned term enters the reward targets (0: live
    from the first update, with random discriminators); ``None``: from ``schedule``."""
    disc_balanced: bool | None = None
    """Train the discriminators on class-balanced batches (``disc_per_class`` positives and
    as many negatives per stage, drawn from demos and replay, as the public code does)
    instead of the world-model batch; ``None``: from ``schedule``."""
    disc_per_class: int = 0
    """With ``disc_balanced``: examples per class and stage in each discriminator batch, so
    ``2 * N * disc_per_class`` encoded states per update (0: ``batch_size / 2``, how the
    toy-task results were measured). The public code draws ``2 * batch_size`` states and cuts
    each stage's classes to the smaller one, typically fewer than ``batch_size`` in all; at
    ``batch_size / (2 N)`` ours encodes ``batch_size``. Not a speed lever: at the toy config
    DEMO3's step costs +12.3 / +12.1 / +11.9 % over tdmpc2 at 64 / 32 / 16 per class
    (``benchmarks/bench_agent.py --modes ...,demo3:disc_per_class=16``)."""
    disc_window: int = 0
    """With ``disc_balanced``: a state is a positive of its stage's discriminator only within
    this many steps before its episode passes the stage; the episode's earlier states of that
    stage become negatives (0: every state of an episode that passes the stage is a positive,
    the paper's maximum-stage labels).
    Why: measured on ToyPickPlace (state, seed 3 at 10k, the last 40 episodes), the paper's
    labels make the stage-0 discriminator tell passing from failing episodes at every distance
    from the block (mean tanh(delta_0) +0.73 against -0.99 at 0.3-0.5 from it, +0.01 right
    beside it in passing episodes): it recognises the episode's block and goal, which do not
    change before the grasp, rather than progress towards the next stage."""
    disc_encoder_grad: bool | None = None
    """Let the discriminators' loss train the encoder, as the paper's total loss does
    (Section 3.3); the public code trains them on detached latents with their own
    optimiser, so the encoder never sees that loss. ``None``: from ``schedule``; the
    ``stagegym`` preset detaches, measured on ToyPickPlace (seed 1, 10 episodes): the
    planner at 0.1/0.3/0.4/0.7 at 1k-4k interactions detached against 0.0/0.2/0.4/0.3 with
    the gradient, the prior at 0.3-0.5 against 0.1-0.2 (the encoder, shared with BC's
    prior, is what the extra loss pulled away)."""
    bc_steps: int | None = None
    """Phase 1, behavioural cloning on the demos before the first interaction: maximum BC
    gradient steps (no env steps, not counted in ``steps``). ``None``: from ``preset``:
    ``paper`` 20,000 (7-15 min on a CPU core with the 5M model), ``cpu`` 4,000 (a few
    minutes), ``smoke`` 50 (a second or two)."""
    bc_loss: str | None = None
    """Phase 1 loss: ``nll`` (``-log pi(a|z)`` with the ``bc_min_log_std`` floor) or
    ``mse`` (squared error of the squashed mean, the public code's); ``None``: ``schedule``,
    whose ``stagegym`` preset takes the simulator's (``BC_LOSS``: MSE on ManiSkill, NLL
    elsewhere)."""
    bc_lr: float = 3e-4
    """Phase 1 learning rate (policy and encoder)."""
    bc_min_log_std: float = 0.0
    """Phase 1: floor of the policy's log std inside the BC likelihood (see
    ``WorldModel.log_prob_of``: without it the likelihood of saturated scripted actions
    collapses sigma instead of fitting the mean)."""
    bc_eval_every: int | None = None
    """Phase 1: evaluate the BC policy every this many steps (early stopping on the best);
    ``None``: from ``preset`` (``paper``: 2,000)."""
    bc_patience: int = 3
    """Phase 1: stop after this many evaluations without improvement."""
    eval_every: int = 10_000
    """Phase 2: evaluate every this many env steps."""
    eval_episodes: int | None = None
    """Episodes per evaluation (``None``: from ``preset``; ``paper``: 10)."""
    checkpoint_every: int = 5_000
    """Save a resumable checkpoint every this many env steps (and at every episode end
    after it)."""
    save_video: bool = True
    """Write an mp4 of the first evaluation episode."""
    device: str = "auto"
    """``auto`` (CUDA if available, else CPU), ``cpu``, ``cuda``, ``cuda:1`` ..."""
    bf16: bool = True
    """bfloat16 autocast (with channels_last for pixels) on CPUs with AMX or on CUDA."""
    threads: int = 0
    """torch CPU threads (0: leave torch's default)."""
    run_dir: str = "runs"
    """Parent folder of the run directory."""
    run_name: str = ""
    """Run directory name (empty: ``<task>-<mode>-s<seed>``)."""
    extra: dict[str, Any] = field(default_factory=dict)
    """Free-form notes stored with the config."""

    def __post_init__(self) -> None:
        self._apply_preset()
        if self.mode not in _MODES:
            raise ValueError(f"mode must be one of {list(_MODES)}, got {self.mode!r}")
        defaults = _MODES[self.mode]
        if self.learned_reward is None:
            self.learned_reward = defaults[0]
        if self.pretrain is None:
            self.pretrain = defaults[1]
        if self.demo_oversampling is None:
            self.demo_oversampling = defaults[2]
        if self.schedule not in SCHEDULES:
            raise ValueError(f"schedule must be one of {list(SCHEDULES)}, got {self.schedule!r}")
        preset = SCHEDULES[self.schedule]
        if self.seed_policy is None:
            self.seed_policy = "bc" if self.pretrain else "random"
        if self.seed_policy not in ("bc", "random"):
            raise ValueError(f"seed_policy must be 'bc' or 'random', got {self.seed_policy!r}")
        if self.seed_policy == "bc" and not self.pretrain:
            raise ValueError("seed_policy='bc' needs pretrain (there is no BC policy to seed with)")
        if self.seed_steps is None:
            random_seeding = self.seed_policy == "random"
            self.seed_steps = RANDOM_SEED_STEPS if random_seeding else preset["seed_steps"]
        if self.seed_burst is None:
            self.seed_burst = True if self.seed_policy == "random" else preset["seed_burst"]
        if self.anneal_steps is None:
            # an explicit alpha0 is the rule; without a BC policy nothing anneals
            if self.alpha0 is not None or not self.pretrain:
                self.anneal_steps = 0
            elif preset["anneal_steps"] == "task":
                self.anneal_steps = task_anneal_steps(self.task)
            else:
                self.anneal_steps = int(preset["anneal_steps"])
        if self.mppi_prior_std is None:
            self.mppi_prior_std = task_prior_std(self.task)
        if self.mppi_prior_std <= 0:
            raise ValueError(f"mppi_prior_std must be > 0, got {self.mppi_prior_std}")
        for key in _SWITCHES:
            if getattr(self, key) is None:
                # the planner remedies answer demo-derived data: without pretraining (plain
                # TD-MPC2, random seeding) the planner is TD-MPC2's own
                own = key.startswith("mppi_") and not self.pretrain
                value = SCHEDULES["paper"][key] if own else preset[key]
                if value == "task":
                    value = _BY_SIMULATOR[key][_simulator(self.task)]
                setattr(self, key, value)
        if self.anneal_steps < 0:
            raise ValueError(f"anneal_steps must be >= 0, got {self.anneal_steps}")
        if self.anneal_steps > 0:
            self.alpha0 = 1.0 / self.anneal_steps
        if self.bc_loss not in ("nll", "mse"):
            raise ValueError(f"bc_loss must be 'nll' or 'mse', got {self.bc_loss!r}")
        if self.seed_steps < 0:
            raise ValueError(f"seed_steps must be >= 0, got {self.seed_steps}")
        if self.disc_window < 0:
            raise ValueError(f"disc_window must be >= 0, got {self.disc_window}")
        if self.disc_input not in ("obs", "latent"):
            raise ValueError(f"disc_input must be 'obs' or 'latent', got {self.disc_input!r}")
        if self.disc_target not in TARGETS:
            raise ValueError(f"disc_target must be one of {TARGETS}, got {self.disc_target!r}")
        if self.disc_activation not in ACTIVATIONS:
            raise ValueError(
                f"disc_activation must be one of {sorted(ACTIVATIONS)}, got "
                f"{self.disc_activation!r}"
            )
        if not 0.0 < self.disc_progress_discount <= 1.0:
            raise ValueError(
                f"disc_progress_discount must be in (0, 1], got {self.disc_progress_discount}"
            )
        if self.stages is not None and self.stages < 1:
            raise ValueError(f"stages must be >= 1, got {self.stages}")
        if self.reward_mode not in ("stages", "dense"):
            raise ValueError(f"reward_mode must be 'stages' or 'dense', got {self.reward_mode!r}")
        if self.reward_mode == "dense" and (
            self.learned_reward or self.pretrain or self.demo_oversampling
        ):
            raise ValueError(
                "reward_mode='dense' is for mode='tdmpc2' (learned_reward, pretrain and "
                "demo_oversampling off): the demos carry stage rewards, and the learned reward "
                "densifies the stage reward it replaces"
            )
        if self.reward_quality_episodes < 0:
            raise ValueError(
                f"reward_quality_episodes must be >= 0, got {self.reward_quality_episodes}"
            )
        if self.disc_per_class < 0:
            raise ValueError(f"disc_per_class must be >= 0, got {self.disc_per_class}")
        if not 0 <= self.mppi_pessimism_members <= self.num_q:
            raise ValueError(
                f"mppi_pessimism_members must be in 0..num_q={self.num_q} (0: all), "
                f"got {self.mppi_pessimism_members}"
            )
        if self.model_size not in MODEL_SIZES:
            raise ValueError(
                f"model_size must be one of {list(MODEL_SIZES)}, got {self.model_size!r}"
            )
        for key, value in MODEL_SIZES[self.model_size].items():
            if not getattr(self, key):
                setattr(self, key, value)
        check_beta(self.beta)
        if self.obs not in ("rgb", "state"):
            raise ValueError(f"obs must be 'rgb' or 'state', got {self.obs!r}")
        self._check_ranges()

    def _check_ranges(self) -> None:
        """The counts, ratios and rates a run divides by or loops over, in the SB3 trainer's
        words (``eval_every=0`` would divide by zero, ``eval_episodes=0`` average nothing)."""
        for name in ("steps", "eval_every", "eval_episodes", "checkpoint_every", "batch_size",
                     "buffer_size", "horizon", "bc_eval_every", "bc_patience", "iterations",
                     "num_samples", "num_elites"):  # fmt: skip
            value = getattr(self, name)
            if value is not None and value < 1:
                raise ValueError(f"{name} must be >= 1, got {value}")
        for name in ("num_demos",):
            value = getattr(self, name)
            if value is not None and value < 1:
                raise ValueError(f"{name} must be >= 1 or None, got {value}")
        for name in ("bc_steps", "num_pi_trajs"):
            value = getattr(self, name)
            if value is not None and value < 0:
                raise ValueError(f"{name} must be >= 0, got {value}")
        if not self.utd > 0:
            raise ValueError(f"utd must be > 0 (updates per env step), got {self.utd}")
        if not 0.0 < self.demo_ratio < 1.0:
            raise ValueError(f"demo_ratio must be in (0, 1), got {self.demo_ratio}")
        if self.bc_noise is not None and not self.bc_noise >= 0:
            raise ValueError(f"bc_noise must be >= 0, got {self.bc_noise}")

    def _apply_preset(self) -> None:
        """Fill the fields left at ``None`` from ``preset``, then from ``paper``
        (``seed_steps`` only where the preset sets it: else ``schedule`` does), and the
        widths left at 0 from the preset unless ``model_size`` is given (then it sets them)."""
        if self.preset not in SIZE_PRESETS:
            raise ValueError(f"preset must be one of {list(SIZE_PRESETS)}, got {self.preset!r}")
        values = {**SIZE_PRESETS["paper"], **SIZE_PRESETS[self.preset]}
        widths = MODEL_SIZES["1M"].keys()
        own_size = self.model_size is not None
        for key, value in values.items():
            current = getattr(self, key)
            if key in widths:
                if current == 0 and not own_size:
                    setattr(self, key, value)
            elif current is None:
                setattr(self, key, value)

    @property
    def effective_discount(self) -> float:
        """The discount the agent uses: ``discount``, or when it is 0 :func:`horizon_discount`
        of the task's horizon."""
        if self.discount:
            return self.discount
        from stagegym.specs import get_spec

        return horizon_discount(get_spec(self.task).horizon)

    @property
    def name(self) -> str:
        if self.run_name:
            return self.run_name
        return f"{self.task.split('/')[-1]}-{self.mode}-s{self.seed}"

    @property
    def disc_examples_per_class(self) -> int:
        """``disc_per_class``, or ``batch_size / 2`` when it is 0."""
        return self.disc_per_class or self.batch_size // 2

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def identity_fields(cls) -> tuple[str, ...]:
        """The fields that make a run what it is: all but ``RESUMABLE_FIELDS``."""
        return tuple(f.name for f in dataclasses.fields(cls) if f.name not in RESUMABLE_FIELDS)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Demo3Config:
        return dataclass_from_dict(cls, data)
