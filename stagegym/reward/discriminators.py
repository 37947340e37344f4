"""The stage discriminators and the dense reward they give, DEMO3's learned reward.

A multi-stage task gives a sparse stage reward ``r_t in {0..N}`` (``N`` = number of stages
counting success). DEMO3 (after DrS) densifies it with one binary classifier per stage:

- the *maximum stage label* of step ``t`` is ``s_t = max_{t' >= t} r_{t'}``: the highest stage
  the trajectory still reaches (:func:`~stagegym.reward.stages.max_stage_labels`);
- the discriminator ``delta_k`` of stage ``k < N`` sees only samples with ``r_t = k`` and
  learns whether the trajectory goes on to leave stage ``k``: BCE against ``1[s_t > k]``
  (:class:`StageDiscriminators`);
- the dense reward is ``r_t + beta * tanh(delta_{r_t}(z_t))`` for ``r_t < N`` and exactly ``N``
  at success (:func:`dense_reward`); ``beta <= 1/3`` keeps the stage bands
  ``[k - beta, k + beta]`` apart, so a later stage always pays more
  (:func:`~stagegym.reward.stages.check_beta`).

This module is pure (numpy + torch, no Gymnasium): the reward learner
(:mod:`stagegym.reward.learner`) and the DEMO3 agent both build on it.

Example:
    >>> import numpy as np
    >>> dense_reward(np.array([0, 1, 2]), np.array([0.0, 20.0, -5.0]), num_stages=2).round(3)
    array([0.   , 1.333, 2.   ])
"""

from __future__ import annotations

from typing import TypeVar

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from stagegym.reward.stages import MAX_BETA, check_beta

__all__ = ["StageDiscriminators", "dense_reward"]

ArrayT = TypeVar("ArrayT", np.ndarray, torch.Tensor)


def dense_reward(stage: ArrayT, logits: ArrayT, num_stages: int, beta: float = MAX_BETA) -> ArrayT:
    """The learned dense reward ``r + beta * tanh(logit)`` for ``r < N``, exactly ``N`` at ``N``.

    ``stage`` holds stage rewards in ``{0..N}``, ``logits`` the discriminator output of each
    sample's own stage (:meth:`StageDiscriminators.logits`), same shape. Works on numpy
    arrays (stages outside ``{0..N}`` raise) and torch tensors (not checked, so that no GPU
    sync is forced); returns a float array/tensor.

    Example:
        >>> dense_reward(torch.tensor([0, 1]), torch.tensor([100.0, -100.0]), 3, beta=0.25)
        tensor([0.2500, 0.7500])
        >>> dense_reward(np.array([1]), np.array([0.0]), num_stages=2, beta=0.4)
        Traceback (most recent call last):
        ...
        ValueError: beta must be in [0, 1/3] so that stage rewards never overlap (stage k's band is [k - beta, k + beta]); got beta=0.4
    """  # noqa: E501
    beta = check_beta(beta)
    num_stages = int(num_stages)
    if num_stages < 1:
        raise ValueError(f"num_stages must be >= 1, got {num_stages}")
    if isinstance(stage, torch.Tensor):
        logits = torch.as_tensor(logits, device=stage.device)
        dtype = logits.dtype if logits.is_floating_point() else torch.float32
        base = stage.to(dtype)
        learned = beta * torch.tanh(logits.to(dtype))
        return torch.where(stage >= num_stages, torch.full_like(base, num_stages), base + learned)
    stage_arr = np.asarray(stage)
    logit_arr = np.asarray(logits, dtype=np.float64)
    if stage_arr.shape != logit_arr.shape:
        raise ValueError(
            f"stage and logits must have the same shape, got {stage_arr.shape} and "
            f"{logit_arr.shape}"
        )
    if stage_arr.size and (stage_arr.min() < 0 or stage_arr.max() > num_stages):
        raise ValueError(
            f"stage rewards must lie in {{0..{num_stages}}}, got values in "
            f"[{stage_arr.min()}, {stage_arr.max()}]"
        )
    base = stage_arr.astype(np.float64)
    out = np.where(stage_arr >= num_stages, float(num_stages), base + beta * np.tanh(logit_arr))
    return out


class StageDiscriminators(nn.Module):
    """One small MLP ``delta_k`` per stage ``k < N`` on a feature vector ``z``.

    Each MLP is ``Linear(feature_dim, hidden_dim) -> activation -> Linear(hidden_dim, 1)``;
    the paper's appendix prints ``hidden_dim=32`` with a sigmoid activation, the defaults
    here. Stage ``N`` (success) needs no discriminator: its reward is exactly ``N``.

    Args:
        feature_dim: size of ``z`` (e.g. the encoder's output).
        num_stages: ``N``, the number of stages counting success.
        hidden_dim: width of each MLP.
        activation: module class for the hidden layer.

    Example:
        >>> _ = torch.manual_seed(0)
        >>> disc = StageDiscriminators(feature_dim=4, num_stages=2)
        >>> z = torch.randn(6, 4)
        >>> stage = torch.tensor([0, 0, 1, 1, 2, 2])
        >>> labels = torch.tensor([1, 0, 2, 1, 2, 2])   # maximum stage labels s_t
        >>> disc.logits(z, stage).shape
        torch.Size([6])
        >>> loss = disc.loss(z, stage, labels)
        >>> loss.backward()
        >>> bool(loss > 0)
        True
    """

    def __init__(
        self,
        feature_dim: int,
        num_stages: int,
        hidden_dim: int = 32,
        activation: type[nn.Module] = nn.Sigmoid,
    ) -> None:
        super().__init__()
        if num_stages < 1:
            raise ValueError(f"num_stages must be >= 1, got {num_stages}")
        if feature_dim < 1 or hidden_dim < 1:
            raise ValueError(
                f"feature_dim and hidden_dim must be >= 1, got {feature_dim}, {hidden_dim}"
            )
        self.feature_dim = int(feature_dim)
        self.num_stages = int(num_stages)
        self.hidden_dim = int(hidden_dim)
        self.nets = nn.ModuleList(
            nn.Sequential(
                nn.Linear(feature_dim, hidden_dim), activation(), nn.Linear(hidden_dim, 1)
            )
            for _ in range(num_stages)
        )

    def all_logits(self, z: torch.Tensor) -> torch.Tensor:
        """Logits of every discriminator, shape ``(..., N)``: column ``k`` is ``delta_k(z)``."""
        if z.shape[-1] != self.feature_dim:
            raise ValueError(
                f"StageDiscriminators expects features of size {self.feature_dim}, "
                f"got shape {tuple(z.shape)}"
            )
        # N is tiny (1-4), so a loop over the per-stage MLPs costs less than it reads
        return torch.cat([net(z) for net in self.nets], dim=-1)

    def logits(self, z: torch.Tensor, stage: torch.Tensor) -> torch.Tensor:
        """Each sample's own stage's logit ``delta_{r}(z)``; ``0`` where ``r = N``.

        ``z`` has shape ``(..., feature_dim)``, ``stage`` the matching ``(...)`` integer
        stage rewards; the result has shape ``(...)``.
        """
        stage = torch.as_tensor(stage, device=z.device).long()
        every = self.all_logits(z)
        index = stage.clamp(0, self.num_stages - 1).unsqueeze(-1)
        picked = every.gather(-1, index).squeeze(-1)
        return torch.where(stage >= self.num_stages, torch.zeros_like(picked), picked)

    def loss(self, z: torch.Tensor, stage: torch.Tensor, label: torch.Tensor) -> torch.Tensor:
        """Mean over the stages present in the batch of each discriminator's BCE.

        ``delta_k`` is scored on the samples with ``stage == k`` against the target
        ``label > k``, where ``label`` is the maximum stage label ``s_t``
        (:func:`~stagegym.reward.stages.max_stage_labels`); a boolean ``label`` is taken as
        the target itself. A stage with no samples in the batch is skipped; a batch with none
        below ``N`` gives a zero loss (still attached to the graph, so ``backward()`` works).
        """
        stage = torch.as_tensor(stage, device=z.device).long()
        label = torch.as_tensor(label, device=z.device)
        if label.shape != stage.shape or z.shape[:-1] != stage.shape:
            raise ValueError(
                "z, stage and label must share their batch shape; got "
                f"{tuple(z.shape)}, {tuple(stage.shape)}, {tuple(label.shape)}"
            )
        target = label if label.dtype == torch.bool else label > stage
        every = self.all_logits(z)
        losses = []
        for k in range(self.num_stages):
            mask = stage == k
            # a Python-side check keeps the skipped stages out of the mean; it syncs once
            # per stage on a GPU, negligible beside the encoder's update
            if bool(mask.any()):
                losses.append(
                    F.binary_cross_entropy_with_logits(every[..., k][mask], target[mask].float())
                )
        if not losses:
            return every.sum() * 0.0
        return torch.stack(losses).mean()
