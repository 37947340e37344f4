"""The agent's configuration: one typed dataclass, a docstring per field.

Defaults follow the DEMO3 paper's appendix (hyperparameter table) and TD-MPC2 where the
paper defers to it. ``mode`` picks the paper's variants: ``"demo3"`` (everything on),
``"tdmpc2"`` (no learned reward, no pretraining, no demo oversampling) and ``"modem"``
(pretraining + oversampling, no learned reward); the three switches can also be set one by one.
``preset`` sets the size and budget (``smoke``, ``cpu``, ``paper``: see ``SIZE_PRESETS``),
``schedule`` the phase-2 switches (see ``SCHEDULES``); a field given explicitly wins over both.
Where a value depends on the task's simulator, ``SIMULATOR_DEFAULTS`` holds it.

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
    "DEFAULT_SIMULATOR",
    "MODEL_SIZES",
    "RESUMABLE_FIELDS",
    "SCHEDULES",
    "SIMULATOR_DEFAULTS",
    "SIZE_PRESETS",
    "Demo3Config",
    "SimulatorDefaults",
    "horizon_discount",
    "simulator_defaults",
]

#: model presets (TD-MPC2's sizes): latent, MLP and encoder widths
MODEL_SIZES: dict[str, dict[str, int]] = {
    "1M": {"latent_dim": 128, "mlp_dim": 384, "enc_dim": 256, "num_channels": 32},
    "5M": {"latent_dim": 512, "mlp_dim": 512, "enc_dim": 256, "num_channels": 32},
}

#: size and budget presets (``Demo3Config.preset``): values of the fields left at ``None``
#: (the widths at 0). A preset leaves out what it takes from ``paper``, and the widths
#: ``model_size`` gives.
#:
#: - ``smoke``: the tests' tiny agent (widths 32-64, 2 Q members, 16 samples x 2 MPPI
#:   iterations, batch 16, 50 BC steps, 100 seeding steps, 1 evaluation episode).
#: - ``cpu``: the agent of ``make run`` and the CPU sweeps (state observations, the 1M model
#:   at latent 128, 128-wide MLPs, 128 samples x 3 iterations, batch 128, 4,000 BC steps).
#: - ``paper``: the paper's and TD-MPC2's sizes (pixels, the 5M model, 512 samples x 6
#:   iterations, batch 256, 20,000 BC steps), a GPU job.
#:
#: ``cpu`` and ``paper`` compile the planner and the activations (their seconds of
#: compilation pay back within a few thousand steps), ``cpu`` from state observations at
#: 10k steps or more the update too; ``smoke`` stays eager.
SIZE_PRESETS: dict[str, dict[str, Any]] = {
    "paper": {"obs": "rgb", "model_size": "5M", "num_q": 5, "num_samples": 512, "iterations": 6,
              "num_elites": 64, "num_pi_trajs": 24, "batch_size": 256, "bc_steps": 20_000,
              "bc_eval_every": 2_000, "eval_episodes": 10, "compile": True},
    "cpu": {"obs": "state", "model_size": "1M", "latent_dim": 128, "mlp_dim": 128,
            "enc_dim": 256, "num_samples": 128, "iterations": 3, "num_elites": 16,
            "num_pi_trajs": 8, "batch_size": 128, "bc_steps": 4_000, "bc_eval_every": 1_000},
    "smoke": {"obs": "state", "model_size": "1M", "latent_dim": 32, "mlp_dim": 64,
              "enc_dim": 32, "num_q": 2, "num_samples": 16, "iterations": 2, "num_elites": 4,
              "num_pi_trajs": 4, "batch_size": 16, "bc_steps": 50, "bc_eval_every": 50,
              "seed_steps": 100, "eval_episodes": 1, "compile": False},
}  # fmt: skip

#: phase-2 schedule presets (``Demo3Config.schedule``): values of the switches left at None;
#: ``"task"`` takes the value from the task's simulator (``SIMULATOR_DEFAULTS``).
#: ``seed_steps`` applies to BC-policy seeding; random seeding (no pretraining) always uses
#: TD-MPC2's max(1000, 5 episodes) = 1000 steps with a burst, as the paper's TD-MPC2 does,
#: and TD-MPC2's own planner (the ``mppi_*`` remedies are for demo-derived data).
SCHEDULES: dict[str, dict[str, Any]] = {
    "stagegym": {"seed_steps": 1000, "seed_burst": True, "alpha0": 5e-5, "anneal_steps": "task",
                 "pi_bc_coef": 1.0,
                 "disc_gate": 500, "disc_balanced": True, "disc_encoder_grad": False,
                 "disc_input": "obs", "disc_target": "progress", "disc_dim": 64,
                 "disc_layers": 2, "disc_activation": "relu",
                 "bc_loss": "task", "mppi_prior_init": True, "mppi_prior_std": "task",
                 "bc_noise": "task",
                 "mppi_eval_mean": True, "mppi_bc_anchor": True, "mppi_pessimism": True},
    "paper": {"seed_steps": 0, "seed_burst": False, "alpha0": 5e-5, "anneal_steps": 0,
              "pi_bc_coef": 0.0,
              "disc_gate": 0, "disc_balanced": False, "disc_encoder_grad": True,
              "disc_input": "latent", "disc_target": "max_stage", "disc_dim": 32,
              "disc_layers": 1, "disc_activation": "sigmoid",
              "bc_loss": "nll", "mppi_prior_init": False, "mppi_prior_std": "task",
              "bc_noise": 0.0, "mppi_eval_mean": False,
              "mppi_bc_anchor": False, "mppi_pessimism": False},
    "public": {"seed_steps": 16_000, "seed_burst": True, "alpha0": 5e-5, "anneal_steps": "task",
               "pi_bc_coef": 0.0,
               "disc_gate": 0, "disc_balanced": True, "disc_encoder_grad": False,
               "disc_input": "latent", "disc_target": "max_stage", "disc_dim": 32,
               "disc_layers": 1, "disc_activation": "sigmoid",
               "bc_loss": "mse", "mppi_prior_init": False, "mppi_prior_std": "task",
               "bc_noise": 0.0, "mppi_eval_mean": False,
               "mppi_bc_anchor": False, "mppi_pessimism": False},
}  # fmt: skip


@dataclass(frozen=True)
class SimulatorDefaults:
    """The values a schedule's ``"task"`` entries take on one simulator.

    A simulator without a row in ``SIMULATOR_DEFAULTS`` takes ``DEFAULT_SIMULATOR``, these
    field defaults (Meta-World's values). ``docs/demo3-schedule.md`` records how each row was
    chosen.
    """

    anneal_steps: int = 20_000
    """linear annealing horizon T of the ``stagegym`` and ``public`` schedules"""
    mppi_prior_std: float = 0.05
    """MPPI's initial std around the policy prior's trajectory"""
    bc_noise: float = 0.3
    """std of the noise on the BC policy's phase-2 actions (``stagegym`` schedule)"""
    bc_loss: str = "nll"
    """phase 1's loss (``stagegym`` schedule)"""


#: the defaults of a simulator without a row in ``SIMULATOR_DEFAULTS``
DEFAULT_SIMULATOR = SimulatorDefaults()
#: per-simulator defaults by ``TaskSpec.backend``: the public DEMO3 code's annealing horizons
#: (30k ManiSkill, 20k Meta-World, 5k robosuite), and the values measured on ManiSkill and
#: the built-in tasks; Meta-World and Gymnasium-Robotics take ``DEFAULT_SIMULATOR``
SIMULATOR_DEFAULTS: dict[str, SimulatorDefaults] = {
    "maniskill": SimulatorDefaults(anneal_steps=30_000, bc_noise=0.05, bc_loss="mse"),
    "robosuite": SimulatorDefaults(anneal_steps=5_000),
    "builtin": SimulatorDefaults(anneal_steps=5_000, mppi_prior_std=0.5),
}
#: the fields a ``--resume`` may change (budget, logging, hardware, and ``preset``, whose
#: values are compared field by field); every other field is the run's identity, which a
#: resume must repeat (``stagegym.training.check_same_run``)
RESUMABLE_FIELDS = frozenset({"steps", "eval_every", "eval_episodes", "eval_side_by_side",
                              "checkpoint_every", "save_video", "device", "bf16", "threads",
                              "compile", "compile_update", "keep_freed_memory", "run_dir",
                              "run_name", "extra", "preset"})  # fmt: skip
#: the switches ``schedule`` fills (besides the seeding and annealing ones)
_SWITCHES = ("alpha0", "pi_bc_coef", "disc_gate", "disc_balanced", "disc_encoder_grad",
             "disc_input", "disc_target", "disc_dim", "disc_layers", "disc_activation",
             "bc_loss", "bc_noise", "mppi_prior_init", "mppi_prior_std", "mppi_eval_mean",
             "mppi_bc_anchor", "mppi_pessimism")  # fmt: skip
#: TD-MPC2's discount rule (its ``config.yaml``: discount_denom, discount_min, discount_max)
DISCOUNT_DENOM, DISCOUNT_MIN, DISCOUNT_MAX = 5, 0.95, 0.995
#: TD-MPC2's random seeding: max(1000, 5 episodes of 100 steps)
RANDOM_SEED_STEPS = 1000


def simulator_defaults(task: str) -> SimulatorDefaults:
    """The defaults of ``task``'s simulator (a registered id, bare or full); an unknown id
    raises :class:`stagegym.UnknownTaskError` with suggestions.

    Example:
        >>> simulator_defaults("StageGym/PickPlace-v0").anneal_steps
        30000
        >>> simulator_defaults("ToyPickPlace").mppi_prior_std
        0.5
        >>> simulator_defaults("FetchPickAndPlace") == DEFAULT_SIMULATOR
        True
    """
    from stagegym.specs import get_spec

    return SIMULATOR_DEFAULTS.get(get_spec(task).backend, DEFAULT_SIMULATOR)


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
    """Size and budget preset, filling the fields left at ``None`` (``SIZE_PRESETS``): ``smoke``
    (a tiny agent), ``cpu`` (the ``make run`` agent) or ``paper`` (the paper's sizes)."""
    learned_reward: bool | None = None
    """Train stage discriminators and predict the dense reward (None: from ``mode``)."""
    pretrain: bool | None = None
    """Phase 1 behavioural cloning before interaction (None: from ``mode``)."""
    demo_oversampling: bool | None = None
    """Draw ``demo_ratio`` of each batch from the demos (None: from ``mode``)."""
    seed: int = 1
    """Seeds torch, numpy, the env and the buffers."""
    steps: int = 100_000
    """Interaction budget: environment steps of phase 2 (phase 1's BC steps not counted)."""
    demos: str | None = None
    """Demo source: a file or a task id (``None``: the task's shipped demos)."""
    num_demos: int | None = None
    """Use only the first ``num_demos`` episodes (``None``: the paper's count)."""
    obs: str | None = None
    """``rgb`` (cameras + proprio) or ``state`` (privileged state vector); ``None``: from
    ``preset``."""
    stages: int | None = None
    """The task's stage granularity where it has one (``ToyStack``: 1, 2 or 3); ``None``: the
    task's own."""
    reward_mode: str = "stages"
    """What the agent learns from: ``stages`` or ``dense``, the simulator's dense reward
    (``mode="tdmpc2"`` only)."""
    image_size: int | None = None
    """Image size override (``None``: the task's)."""
    model_size: str | None = None
    """``1M`` or ``5M`` (TD-MPC2 presets); ``None``: from ``preset``."""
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
    """Q-ensemble size (``None``: from ``preset``)."""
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
    """MPPI iterations per step (``None``: from ``preset``)."""
    num_samples: int | None = None
    """MPPI action sequences per iteration (``None``: from ``preset``)."""
    num_elites: int | None = None
    """Elite sequences kept per MPPI iteration (``None``: from ``preset``)."""
    num_pi_trajs: int | None = None
    """Sequences proposed by the policy prior per MPPI iteration (``None``: from ``preset``)."""
    min_std: float = 0.05
    """Lower bound of the MPPI standard deviation."""
    max_std: float = 2.0
    """Initial MPPI standard deviation."""
    mppi_prior_init: bool | None = None
    """Start MPPI's Gaussian at the policy prior's trajectory with std ``mppi_prior_std``
    instead of at 0 with ``max_std`` (TD-MPC2); ``None``: from ``schedule``."""
    mppi_eval_mean: bool | None = None
    """In evaluation, act with MPPI's score-weighted mean instead of an elite drawn by score
    (TD-MPC2); ``None``: from ``schedule``."""
    mppi_bc_anchor: bool | None = None
    """With ``mppi_prior_init``: centre MPPI's first action on the frozen BC policy's action;
    ``None``: from ``schedule``."""
    mppi_pessimism: bool | None = None
    """Score MPPI's trajectories with the minimum over Q members instead of the mean of two
    random ones (TD-MPC2); ``None``: from ``schedule``."""
    mppi_pessimism_members: int = 0
    """With ``mppi_pessimism``: the minimum over this many members drawn per planning step
    (0: all ``num_q``)."""
    mppi_prior_std: float | None = None
    """Initial MPPI std around the prior's trajectory (with ``mppi_prior_init``); ``None``:
    the task's simulator's (``SIMULATOR_DEFAULTS``)."""
    bc_noise: float | None = None
    """Std of Gaussian noise on the frozen BC policy's phase-2 actions; ``None``: from
    ``schedule`` (``stagegym``: the task's simulator's)."""
    temperature: float = 0.5
    """MPPI softmax temperature."""
    log_std_min: float = -10.0
    """Policy prior: lower bound of the log std."""
    log_std_max: float = 2.0
    """Policy prior: upper bound of the log std."""
    entropy_coef: float = 1e-4
    """Policy prior entropy coefficient."""
    batch_size: int | None = None
    """Batch size of every update (``None``: from ``preset``)."""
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
    """Discount; 0: TD-MPC2's rule from the task's episode length (``horizon_discount``)."""
    utd: float = 1.0
    """Updates per environment step."""
    schedule: str = "stagegym"
    """Phase-2 schedule preset filling the switches left at ``None`` (``SCHEDULES``):
    ``stagegym`` (the default), ``paper`` (Algorithm 1 as written) or ``public`` (the public
    DEMO3 code)."""
    seed_steps: int | None = None
    """Seeding interactions before the first update (``None``: from ``preset`` or
    ``schedule``; random seeding: TD-MPC2's 1000)."""
    seed_policy: str | None = None
    """Who acts while seeding: ``bc`` (the frozen BC policy) or ``random`` (uniform actions,
    TD-MPC2); ``None``: ``bc`` with ``pretrain``."""
    seed_burst: bool | None = None
    """Run ``seed_steps * utd`` updates in one burst when seeding ends; ``None``: from
    ``schedule``."""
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
    """What the discriminators read: ``obs`` (through their own encoder) or ``latent`` (the
    world model's, the paper's); ``None``: from ``schedule``."""
    disc_target: str | None = None
    """The discriminators' targets (:func:`stagegym.reward.stage_targets`): ``progress`` or
    ``max_stage`` (the paper's); ``None``: from ``schedule``."""
    term_shaping: str = "bonus"
    """How the learned term enters the reward targets: ``bonus``, ``r + beta tanh(delta(s'))``
    (the paper's), or ``potential``, ``r + gamma phi(s') - phi(s)`` with that term as ``phi``
    (:func:`stagegym.reward.potential_shaped_reward`)."""
    term_tau: float = 1.0
    """Rate at which the copy of the discriminators (encoder included) that scores the reward
    targets' learned term follows the trained ones; 1: the trained ones themselves (the
    paper's)."""
    disc_progress_discount: float = 0.9
    """Per-step discount of the ``progress`` targets towards the next stage."""
    disc_bootstrap: bool = False
    """Bootstrap the ``progress`` targets one step from a slowly updated copy of the
    discriminators on each example's next state
    (:func:`stagegym.reward.discriminators.bootstrapped_targets`; needs ``disc_balanced``)."""
    disc_negatives: str = "all"
    """Whose failing segments (states of a stage never passed) are the discriminators'
    negatives: ``all`` episodes', or the ``seeding`` episodes' only (later episodes lend
    their passing segments alone); needs ``disc_balanced``."""
    disc_neighbour_radius: float = 0.0
    """Radius (per square root of the feature size) within which a passing state lends its
    target to failing ones of its stage (``stagegym.reward.discriminators.neighbour_targets``;
    0: off)."""
    reward_quality_episodes: int = 10
    """Held-out expert rollouts per random-action rate on which every evaluation scores the
    learned reward, beside the planner's own evaluation episodes (:mod:`stagegym.reward.quality`;
    0: neither)."""
    disc_lr: float = 3e-4
    """Discriminator learning rate."""
    alpha0: float | None = None
    """Annealing rate: P(plan) = min(1, alpha0 * t) at interaction t, else the BC policy acts;
    used when ``anneal_steps`` is 0; ``None``: from ``schedule``."""
    anneal_steps: int | None = None
    """Linear annealing horizon T, P(BC) = (T - t) / T (0: the ``alpha0`` rule); ``None``: 0
    without ``pretrain`` or with ``alpha0`` given, else from ``schedule``."""
    pi_bc_coef: float | None = None
    """Weight of a BC term (squared error of the prior's mean action) on the demo rows of
    every policy-prior update; ``None``: from ``schedule``."""
    pi_bc_encoder: bool = True
    """Let the ``pi_bc_coef`` term train the encoder too (on the demo rows' latents)."""
    disc_gate: int | None = None
    """Discriminator updates before the learned term enters the reward targets (0: from the
    first update); ``None``: from ``schedule``."""
    disc_balanced: bool | None = None
    """Train the discriminators on class-balanced batches from demos and replay instead of the
    world-model batch; ``None``: from ``schedule``."""
    disc_per_class: int = 0
    """With ``disc_balanced``: examples per class and stage in each discriminator batch
    (0: ``batch_size / 2``)."""
    disc_window: int = 0
    """With ``disc_balanced``: positives only within this many steps before the episode
    passes the stage, earlier ones negatives (0: the paper's maximum-stage labels)."""
    disc_encoder_grad: bool | None = None
    """Let the discriminators' loss train the encoder (the paper) instead of reading detached
    latents (the public code); ``None``: from ``schedule``."""
    bc_steps: int | None = None
    """Phase 1: maximum BC gradient steps on the demos (no interaction); ``None``: from
    ``preset``."""
    bc_loss: str | None = None
    """Phase 1 loss: ``nll`` (``-log pi(a|z)``, floored by ``bc_min_log_std``) or ``mse``
    (of the squashed mean); ``None``: from ``schedule`` (``stagegym``: the simulator's)."""
    bc_lr: float = 3e-4
    """Phase 1 learning rate (policy and encoder)."""
    bc_min_log_std: float = 0.0
    """Phase 1: floor of the policy's log std inside the BC likelihood (see
    ``WorldModel.log_prob_of``)."""
    bc_eval_every: int | None = None
    """Phase 1: evaluate the BC policy every this many steps, early stopping on the best;
    ``None``: from ``preset``."""
    bc_patience: int = 3
    """Phase 1: stop after this many evaluations without improvement."""
    eval_every: int = 10_000
    """Phase 2: evaluate every this many env steps."""
    eval_episodes: int | None = None
    """Episodes per evaluation (``None``: from ``preset``)."""
    eval_side_by_side: int | None = None
    """Evaluation episodes run at once, one env each and one batched search per step
    (``None``: all of ``eval_episodes`` on the built-in tasks, 1 on the simulators)."""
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
    compile: bool | None = None
    """``torch.compile`` the planner's trajectory scoring and the model's Mish activations
    (``None``: from ``preset``); where compilation fails (on CPU it needs a C++ compiler) the
    run warns and runs that part eagerly."""
    compile_update: bool | None = None
    """``torch.compile`` the update's losses, forward and backward (``None``: with ``compile``
    in the ``cpu`` preset from state at 10k steps or more); a failed compilation warns and
    updates eagerly."""
    keep_freed_memory: bool = True
    """On CPU, let the process reuse the memory it frees
    (:func:`stagegym.devices.keep_freed_memory`)."""
    run_dir: str = "runs"
    """Parent folder of the run directory."""
    run_name: str = ""
    """Run directory name (empty: ``<task>-<mode>-s<seed>``)."""
    extra: dict[str, Any] = field(default_factory=dict)
    """Free-form notes stored with the config."""

    def __post_init__(self) -> None:
        self._apply_preset()
        if self.compile_update is None:
            # it pays where the update is per-operation overhead (the cpu preset's small
            # model; at the 1M / 5M widths it is level, with images slower), once a budget
            # repays its first compilation with a cold kernel cache
            small = self.preset == "cpu" and self.obs == "state"
            self.compile_update = bool(self.compile) and small and self.steps >= 10_000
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
            else:
                self.anneal_steps = int(self._schedule_value(self.schedule, "anneal_steps"))
        for key in _SWITCHES:
            if getattr(self, key) is None:
                # the planner remedies answer demo-derived data: without pretraining (plain
                # TD-MPC2, random seeding) the planner is TD-MPC2's own
                own = key.startswith("mppi_") and not self.pretrain
                setattr(self, key, self._schedule_value("paper" if own else self.schedule, key))
        if self.mppi_prior_std <= 0:
            raise ValueError(f"mppi_prior_std must be > 0, got {self.mppi_prior_std}")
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
        if self.term_shaping not in ("bonus", "potential"):
            raise ValueError(
                f"term_shaping must be 'bonus' or 'potential', got {self.term_shaping!r}"
            )
        if not 0.0 < self.term_tau <= 1.0:
            raise ValueError(f"term_tau must be in (0, 1], got {self.term_tau}")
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
        if self.disc_negatives not in ("all", "seeding"):
            raise ValueError(
                f"disc_negatives must be 'all' or 'seeding', got {self.disc_negatives!r}"
            )
        if self.disc_negatives == "seeding" and not self.disc_balanced:
            raise ValueError("disc_negatives='seeding' needs disc_balanced (balanced batches)")
        if self.disc_bootstrap and (self.disc_target != "progress" or not self.disc_balanced):
            raise ValueError(
                "disc_bootstrap needs disc_target='progress' and disc_balanced, got "
                f"disc_target={self.disc_target!r}, disc_balanced={self.disc_balanced}"
            )
        if self.disc_neighbour_radius < 0:
            raise ValueError(
                f"disc_neighbour_radius must be >= 0, got {self.disc_neighbour_radius}"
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
        if self.eval_side_by_side is None:
            from stagegym.specs import get_spec

            builtin = get_spec(self.task).backend == "builtin"
            self.eval_side_by_side = self.eval_episodes if builtin else 1
        for key, value in MODEL_SIZES[self.model_size].items():
            if not getattr(self, key):
                setattr(self, key, value)
        check_beta(self.beta)
        if self.obs not in ("rgb", "state"):
            raise ValueError(f"obs must be 'rgb' or 'state', got {self.obs!r}")
        self._check_ranges()

    def _schedule_value(self, schedule: str, key: str) -> Any:
        """``SCHEDULES[schedule][key]``, a ``"task"`` entry read from the task's simulator
        (:func:`simulator_defaults`)."""
        value = SCHEDULES[schedule][key]
        if value == "task":
            value = getattr(simulator_defaults(self.task), key)
        return value

    def _check_ranges(self) -> None:
        """The counts, ratios and rates a run divides by or loops over, in the SB3 trainer's
        words (``eval_every=0`` would divide by zero, ``eval_episodes=0`` average nothing)."""
        for name in ("steps", "eval_every", "eval_episodes", "eval_side_by_side",
                     "checkpoint_every", "batch_size", "buffer_size", "horizon",
                     "bc_eval_every", "bc_patience", "iterations", "num_samples",
                     "num_elites"):  # fmt: skip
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
