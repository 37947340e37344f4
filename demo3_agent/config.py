"""The agent's configuration: one typed dataclass, a docstring per field.

Defaults follow the DEMO3 paper's appendix (hyperparameter table) and TD-MPC2 where the
paper defers to it. ``mode`` picks the paper's variants: ``"demo3"`` (everything on),
``"tdmpc2"`` (no learned reward, no pretraining, no demo oversampling) and ``"modem"``
(pretraining + oversampling, no learned reward); the three switches can also be set one by one.

Example:
    >>> cfg = Demo3Config(task="StageGym/ToyPickPlace-v0", mode="tdmpc2")
    >>> cfg.learned_reward, cfg.pretrain, cfg.demo_oversampling
    (False, False, False)
    >>> Demo3Config(task="x", model_size="1M").latent_dim
    128
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from stagegym.dataclass_cli import dataclass_from_dict

__all__ = ["MODEL_SIZES", "Demo3Config"]

#: model presets (TD-MPC2's sizes): latent, MLP and encoder widths
MODEL_SIZES: dict[str, dict[str, int]] = {
    "1M": {"latent_dim": 128, "mlp_dim": 384, "enc_dim": 256, "num_channels": 32},
    "5M": {"latent_dim": 512, "mlp_dim": 512, "enc_dim": 256, "num_channels": 32},
}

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
    learned_reward: bool | None = None
    """Train stage discriminators and predict the dense reward (None: from ``mode``)."""
    pretrain: bool | None = None
    """Phase 1 behavioural cloning before interaction (None: from ``mode``)."""
    demo_oversampling: bool | None = None
    """Draw ``demo_ratio`` of each batch from the demos (None: from ``mode``)."""
    seed: int = 1
    """Seeds torch, numpy, the env and the buffers."""
    steps: int = 100_000
    """Environment interactions (agent steps) of phase 2."""
    demos: str | None = None
    """Demo source: a file or a task id (``None``: the task's shipped demos)."""
    num_demos: int | None = None
    """Use only the first ``num_demos`` episodes (``None``: the paper's count)."""
    obs: str = "rgb"
    """``rgb`` (cameras + proprio) or ``state`` (privileged state vector, for fast checks)."""
    image_size: int | None = None
    """Image size override (``None``: the task's)."""
    model_size: str = "5M"
    """``1M`` or ``5M`` (TD-MPC2 presets)."""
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
    num_q: int = 5
    """Q-ensemble size."""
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
    iterations: int = 6
    """MPPI iterations per step."""
    num_samples: int = 512
    """MPPI action sequences per iteration."""
    num_elites: int = 64
    """Elite sequences kept per MPPI iteration."""
    num_pi_trajs: int = 24
    """Sequences proposed by the policy prior per MPPI iteration."""
    min_std: float = 0.05
    """Lower bound of the MPPI standard deviation."""
    max_std: float = 2.0
    """Initial MPPI standard deviation."""
    temperature: float = 0.5
    """MPPI softmax temperature."""
    log_std_min: float = -10.0
    """Policy prior: lower bound of the log std."""
    log_std_max: float = 2.0
    """Policy prior: upper bound of the log std."""
    entropy_coef: float = 1e-4
    """Policy prior entropy coefficient."""
    batch_size: int = 256
    """Batch size of every update."""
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
    """Discount (0: TD-MPC2's heuristic from the episode length, 0.95 for 100 steps)."""
    utd: float = 1.0
    """Updates per environment step."""
    seed_steps: int = 0
    """Random-action steps before learning (0: 5 episodes' worth without pretraining, else 0)."""
    demo_ratio: float = 0.5
    """Fraction of each batch from the demos (with ``demo_oversampling``)."""
    beta: float = 1 / 3
    """Scale of the learned reward term (<= 1/3)."""
    disc_dim: int = 32
    """Hidden width of each stage discriminator."""
    disc_lr: float = 3e-4
    """Discriminator learning rate."""
    alpha0: float = 5e-5
    """Annealing: P(plan) = min(1, alpha0 * t); else the frozen BC policy acts."""
    bc_steps: int = 20_000
    """Phase 1: maximum BC gradient steps."""
    bc_lr: float = 3e-4
    """Phase 1 learning rate (policy and encoder)."""
    bc_min_log_std: float = 0.0
    """Phase 1: floor of the policy's log std inside the BC likelihood (see
    ``WorldModel.log_prob_of``: without it the likelihood of saturated scripted actions
    collapses sigma instead of fitting the mean)."""
    bc_eval_every: int = 2_000
    """Phase 1: evaluate the BC policy every this many steps (early stopping on the best)."""
    bc_patience: int = 3
    """Phase 1: stop after this many evaluations without improvement."""
    eval_every: int = 10_000
    """Phase 2: evaluate every this many env steps."""
    eval_episodes: int = 10
    """Episodes per evaluation."""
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
        if self.mode not in _MODES:
            raise ValueError(f"mode must be one of {list(_MODES)}, got {self.mode!r}")
        defaults = _MODES[self.mode]
        if self.learned_reward is None:
            self.learned_reward = defaults[0]
        if self.pretrain is None:
            self.pretrain = defaults[1]
        if self.demo_oversampling is None:
            self.demo_oversampling = defaults[2]
        if self.model_size not in MODEL_SIZES:
            raise ValueError(
                f"model_size must be one of {list(MODEL_SIZES)}, got {self.model_size!r}"
            )
        for key, value in MODEL_SIZES[self.model_size].items():
            if not getattr(self, key):
                setattr(self, key, value)
        if not 0.0 <= self.beta <= 1 / 3 + 1e-9:
            raise ValueError(
                f"beta must be in [0, 1/3] so that stages never overlap, got {self.beta}"
            )
        if self.obs not in ("rgb", "state"):
            raise ValueError(f"obs must be 'rgb' or 'state', got {self.obs!r}")

    @property
    def name(self) -> str:
        if self.run_name:
            return self.run_name
        return f"{self.task.split('/')[-1]}-{self.mode}-s{self.seed}"

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Demo3Config:
        return dataclass_from_dict(cls, data)
