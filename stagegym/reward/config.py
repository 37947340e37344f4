"""The settings of the learned stage reward, in one typed dataclass.

:class:`RewardConfig` holds what :class:`~stagegym.reward.StageRewardLearner`,
:class:`~stagegym.wrappers.DiscriminatorRewardWrapper` and
:class:`~stagegym.wrappers.DiscriminatorRewardVectorWrapper` are tuned with; each of them
takes ``config=`` and the same fields as keyword arguments, which override the config's.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from stagegym.reward.stages import MAX_BETA, TARGETS, check_beta

if TYPE_CHECKING:
    import torch

__all__ = ["ACTIVATIONS", "RewardConfig"]

#: the discriminators' hidden activations by name (``torch.nn`` class names)
ACTIVATIONS = {"relu": "ReLU", "sigmoid": "Sigmoid", "elu": "ELU"}


@dataclass
class RewardConfig:
    """Hyperparameters of the learned dense stage reward; checked when built.

    Example:
        >>> config = RewardConfig(update_every=50, seed=0)
        >>> config.gradient_steps, config.beta == 1 / 3
        (20, True)
        >>> RewardConfig.build(config, lr=1e-3).lr
        0.001
        >>> RewardConfig(demo_ratio=2.0)
        Traceback (most recent call last):
        ...
        ValueError: demo_ratio must be in [0, 1], got 2.0
    """

    beta: float = MAX_BETA
    """Scale of the learned term, in ``[0, 1/3]`` so that the stage bands never overlap."""
    demo_ratio: float = 0.5
    """Fraction of each batch drawn from the demos (when there are both demos and online
    samples)."""
    balanced: bool = False
    """Draw each batch balanced over stages and over positive / zero targets within each
    (``batch_size / (2 N)`` each), instead of uniformly over the samples."""
    update_every: int = 100
    """Env steps between updates. With the default ``gradient_steps`` that is 0.2
    discriminator steps per env step; DEMO3 updates them with its world model, 1 per env step.
    The learned term drifts as the discriminators learn, as it does in the paper: off-policy
    learners keep the reward they saw when the sample was stored."""
    gradient_steps: int = 20
    """Adam steps per update."""
    batch_size: int = 256
    """Samples per gradient step (the paper's 256)."""
    lr: float = 3e-4
    """Adam learning rate (the paper's 3e-4)."""
    hidden_dim: int = 64
    """Width of each stage discriminator's hidden layers (the paper: 32)."""
    num_layers: int = 2
    """Hidden layers of each stage discriminator (the paper: 1)."""
    activation: str = "relu"
    """The discriminators' hidden activation: ``relu`` or ``sigmoid`` (the paper's)."""
    target: str = "progress"
    """Discriminator targets (:func:`~stagegym.reward.stages.stage_targets`): ``progress``
    or the paper's ``max_stage``."""
    progress_discount: float = 0.9
    """Per-step discount of the ``progress`` targets towards the next stage."""
    bootstrap: bool = False
    """Bootstrap the ``progress`` targets one step from the discriminators' own estimate at
    the next state (:func:`~stagegym.reward.discriminators.bootstrapped_targets`)."""
    neighbour_radius: float = 0.4
    """Kernel radius (times the square root of the feature size) within which a passing state
    lends its target to the zero-target states of its stage in a batch
    (:func:`~stagegym.reward.discriminators.neighbour_targets`; 0: off, the paper's)."""
    shaping: str = "bonus"
    """How the learned term enters the reward: ``bonus``, ``r + beta tanh(delta(s'))`` (the
    paper's), or ``potential``, ``r + shaping_discount * phi(s') - phi(s)`` with that term as
    ``phi`` (:func:`~stagegym.reward.discriminators.potential_shaped_reward`)."""
    shaping_discount: float = 0.99
    """With ``shaping="potential"``: the discount of the learner the reward is for."""
    capacity: int = 100_000
    """Online buffer size in samples (memory pages are only used as it fills)."""
    train_encoder: bool | None = None
    """Train the encoder with the discriminators; ``None``: the default encoder is trained, a
    custom one is frozen."""
    device: str | torch.device = "auto"
    """``"auto"`` (CUDA if available), ``"cpu"``, ``"cuda:0"``, ..."""
    seed: int | None = None
    """Seeds the initialisation and the batch sampling (``None``: a fresh random seed)."""
    num_threads: int | None = 1
    """CPU threads for the learner's torch ops (restored afterwards; ``None`` keeps torch's
    setting). One is fastest for these small nets and immune to an oversubscribed machine."""

    def __post_init__(self) -> None:
        self.beta = check_beta(self.beta)
        if not 0.0 <= self.demo_ratio <= 1.0:
            raise ValueError(f"demo_ratio must be in [0, 1], got {self.demo_ratio}")
        for name in ("update_every", "batch_size", "capacity"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.activation not in ACTIVATIONS:
            raise ValueError(
                f"activation must be one of {sorted(ACTIVATIONS)}, got {self.activation!r}"
            )
        if self.target not in TARGETS:
            raise ValueError(f"target must be one of {TARGETS}, got {self.target!r}")
        if self.bootstrap and self.target != "progress":
            raise ValueError(f"bootstrap needs target='progress', got {self.target!r}")
        if not 0.0 < self.progress_discount <= 1.0:
            raise ValueError(f"progress_discount must be in (0, 1], got {self.progress_discount}")
        if self.shaping not in ("bonus", "potential"):
            raise ValueError(f"shaping must be 'bonus' or 'potential', got {self.shaping!r}")
        if not 0.0 < self.shaping_discount <= 1.0:
            raise ValueError(f"shaping_discount must be in (0, 1], got {self.shaping_discount}")
        if not self.neighbour_radius >= 0.0:
            raise ValueError(f"neighbour_radius must be >= 0, got {self.neighbour_radius}")
        for name in ("hidden_dim", "num_layers"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if int(self.gradient_steps) < 0:
            raise ValueError(f"gradient_steps must be >= 0, got {self.gradient_steps}")

    @classmethod
    def build(cls, config: RewardConfig | None = None, /, **overrides: Any) -> RewardConfig:
        """``config`` (default: the defaults) with the fields in ``overrides`` replaced; an
        unknown name raises ``TypeError`` listing the known ones."""
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(overrides) - set(names))
        if unknown:
            raise TypeError(
                f"unknown learned-reward setting(s) {unknown}; the settings are {names}"
            )
        return dataclasses.replace(config or cls(), **overrides)
