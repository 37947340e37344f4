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

from stagegym.extras import missing_extra

try:
    import torch
except ImportError as exc:  # not in the core install
    raise missing_extra("torch", "reward", __name__, exc) from exc
from torch import nn
from torch.nn import functional as F

from stagegym.reward.stages import MAX_BETA, check_beta

__all__ = [
    "StageDiscriminators",
    "bootstrapped_targets",
    "dense_reward",
    "neighbour_targets",
    "potential_shaped_reward",
]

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


def potential_shaped_reward(
    stage_before: ArrayT,
    logits_before: ArrayT,
    stage: ArrayT,
    logits: ArrayT,
    num_stages: int,
    beta: float = MAX_BETA,
    discount: float = 1.0,
) -> ArrayT:
    """The stage reward with the learned term as a potential:
    ``r_t + discount * phi(s_{t+1}) - phi(s_t)``, ``phi = beta * tanh(delta_r(s))`` (0 at
    success), the dense reward's term of the state left (``stage_before``, ``logits_before``)
    and of the state reached (``stage``, ``logits``).

    Unlike :func:`dense_reward`'s bonus, a potential cannot change which behaviour is
    optimal for the stage reward (Ng, Harada and Russell, 1999): along any path the terms
    telescope to the end state's potential minus the start's, so a state that the
    discriminators overrate pays once on arrival and back on departure, never per step.
    Works on numpy arrays and torch tensors like :func:`dense_reward`.

    Example:
        >>> import numpy as np
        >>> before, logits_before = np.array([0, 0, 1]), np.array([0.0, 20.0, 20.0])
        >>> stage, logits = np.array([0, 1, 2]), np.array([20.0, -20.0, 0.0])
        >>> potential_shaped_reward(before, logits_before, stage, logits, 2, beta=0.25).round(3)
        array([0.25, 0.5 , 1.75])
    """
    term_after = dense_reward(stage, logits, num_stages, beta) - stage
    term_before = dense_reward(stage_before, logits_before, num_stages, beta) - stage_before
    return stage + discount * term_after - term_before


def _as_target(label: torch.Tensor, stage: torch.Tensor) -> torch.Tensor:
    """A boolean or floating ``label`` is the target itself; an integer one is a maximum
    stage label ``s_t``, whose target is ``s_t > stage``."""
    if label.dtype == torch.bool or label.is_floating_point():
        return label
    return label > stage


def bootstrapped_targets(
    stage: torch.Tensor,
    next_stage: torch.Tensor,
    continues: torch.Tensor,
    stored: torch.Tensor,
    next_probability: torch.Tensor,
    discount: float,
) -> torch.Tensor:
    """Progress targets bootstrapped one step: ``1`` where the next state passes the stage,
    ``0`` where it falls back below it, else ``discount`` times the discriminator's
    probability at the next state (``next_probability``: its stage's discriminator, of a
    slowly updated copy, on the next state); an episode's last state (``continues`` false)
    keeps its ``stored`` target. Along a passing segment the fixed point is the stored
    progress target ``discount ** (d - 1)``; a segment that never passes no longer gets 0
    everywhere, but what its states lead to. All arguments are ``(...)`` tensors.

    Example:
        >>> stage, following = torch.tensor([0, 0, 0, 1]), torch.tensor([0, 1, 0, 0])
        >>> bootstrapped_targets(stage, following, torch.tensor([True, True, False, True]),
        ...                      torch.tensor([0.0, 1.0, 0.3, 0.0]),
        ...                      torch.tensor([0.5, 0.2, 0.9, 0.9]), discount=0.9)
        tensor([0.4500, 1.0000, 0.3000, 0.0000])
    """
    stored = stored.float()
    target = float(discount) * next_probability.float()
    target = torch.where(next_stage > stage, torch.ones_like(target), target)
    target = torch.where(next_stage < stage, torch.zeros_like(target), target)
    return torch.where(continues, target, stored)


def neighbour_targets(
    z: torch.Tensor, stage: torch.Tensor, target: torch.Tensor, radius: float
) -> torch.Tensor:
    """Soft targets in which each zero target takes the best kernel-weighted target of the
    passing states of its stage in the same batch.

    A state of a segment that never passes has target 0 wherever it was, so the near-misses
    of a learner that does not succeed yet (its segments end close to the next stage) teach
    "close to the next stage is bad". Here such a state ``i`` gets
    ``max_j target_j * exp(-|z_i - z_j|^2 / (2 s^2))`` over the states ``j`` of its stage
    with a positive target, ``s = radius * sqrt(feature_dim)`` (the features are
    standardised or layer-normalised, so ``sqrt(feature_dim)`` is their scale); positive
    targets are kept. ``z`` is ``(..., feature_dim)`` and is read without gradient,
    ``stage`` and ``target`` are ``(...)``, ``target`` taken as :meth:`StageDiscriminators.loss`
    takes its ``label`` (soft, boolean, or integer maximum stage labels). With a radius the
    result is a float tensor shaped like ``target``; ``radius <= 0`` returns ``target``
    unchanged.

    Example:
        >>> z = torch.tensor([[0.0], [0.1], [5.0], [0.0]])
        >>> stage, target = torch.tensor([0, 0, 0, 1]), torch.tensor([1.0, 0.0, 0.0, 0.0])
        >>> neighbour_targets(z, stage, target, radius=0.5).round(decimals=2)
        tensor([1.0000, 0.9800, 0.0000, 0.0000])
    """
    if radius <= 0 or target.numel() == 0:
        return target
    target = _as_target(target, stage).float()
    with torch.no_grad():
        flat_target, flat_stage = target.reshape(-1), stage.reshape(-1)
        flat = z.detach().reshape(len(flat_target), -1).float()
        scale = 2.0 * float(radius) ** 2 * flat.shape[-1]
        # the max of target * kernel as the max of their logs: adds over the pairs, not exps
        lends = torch.where(flat_target > 0, flat_target.log(), float("-inf"))
        score = lends.reshape(1, -1) - torch.cdist(flat, flat).pow(2) / scale
        same = flat_stage.reshape(-1, 1) == flat_stage.reshape(1, -1)
        best = torch.where(same, score, float("-inf")).max(dim=1).values.exp()
        return torch.where(flat_target > 0, flat_target, best).reshape(target.shape)


class StageDiscriminators(nn.Module):
    """One small MLP ``delta_k`` per stage ``k < N`` on a feature vector ``z``.

    Each MLP is ``num_layers`` times ``Linear -> activation`` of width ``hidden_dim``, then
    ``Linear(hidden_dim, 1)``; the paper's appendix prints one layer of 32 with a sigmoid
    activation, the defaults here (:class:`~stagegym.reward.RewardConfig` and the DEMO3
    agent choose wider, deeper ones by default). Stage ``N`` (success) needs no
    discriminator: its reward is exactly ``N``.

    The ``N`` MLPs are stored stacked (``hidden_weight`` is ``(N, feature_dim, hidden_dim)``)
    and run as one batched matmul per layer, so their cost does not grow with ``N`` in
    kernel launches, and the loss is one masked reduction, no loop over stages. They are
    initialised with the draws, in the order, of ``N`` separate ``nn.Linear`` pairs.

    Args:
        feature_dim: size of ``z`` (e.g. the encoder's output).
        num_stages: ``N``, the number of stages counting success.
        hidden_dim: width of each MLP.
        activation: elementwise module class for the hidden layers.
        num_layers: hidden layers per MLP.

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
        num_layers: int = 1,
    ) -> None:
        super().__init__()
        if num_layers < 1:
            raise ValueError(f"num_layers must be >= 1, got {num_layers}")
        if num_stages < 1:
            raise ValueError(f"num_stages must be >= 1, got {num_stages}")
        if feature_dim < 1 or hidden_dim < 1:
            raise ValueError(
                f"feature_dim and hidden_dim must be >= 1, got {feature_dim}, {hidden_dim}"
            )
        self.feature_dim = int(feature_dim)
        self.num_stages = int(num_stages)
        self.hidden_dim = int(hidden_dim)
        self.num_layers = int(num_layers)
        self.activation = activation()
        stages = [
            (_linear_init(feature_dim, hidden_dim), _linear_init(hidden_dim, 1))
            for _ in range(num_stages)
        ]
        # layers 2.. of every stage's MLP, stacked (layer, stage, in, out); none for one layer
        inner = [
            [_linear_init(hidden_dim, hidden_dim) for _ in range(num_stages)]
            for _ in range(self.num_layers - 1)
        ]
        if inner:
            self.inner_weight = nn.Parameter(
                torch.stack([torch.stack([w.t() for w, _ in layer]) for layer in inner])
            )
            self.inner_bias = nn.Parameter(
                torch.stack([torch.stack([b for _, b in layer]).unsqueeze(1) for layer in inner])
            )
        # stored transposed, (in, out), so that the forward is baddbmm(bias, x, weight)
        self.hidden_weight = nn.Parameter(torch.stack([h[0].t() for h, _ in stages]))
        self.hidden_bias = nn.Parameter(torch.stack([h[1] for h, _ in stages]).unsqueeze(1))
        self.out_weight = nn.Parameter(torch.stack([o[0].t() for _, o in stages]))
        self.out_bias = nn.Parameter(torch.stack([o[1] for _, o in stages]).unsqueeze(1))

    def extra_repr(self) -> str:
        return (
            f"feature_dim={self.feature_dim}, num_stages={self.num_stages}, "
            f"hidden_dim={self.hidden_dim}, num_layers={self.num_layers}"
        )

    def all_logits(self, z: torch.Tensor) -> torch.Tensor:
        """Logits of every discriminator, shape ``(..., N)``: column ``k`` is ``delta_k(z)``."""
        if z.shape[-1] != self.feature_dim:
            raise ValueError(
                f"StageDiscriminators expects features of size {self.feature_dim}, "
                f"got shape {tuple(z.shape)}"
            )
        lead = z.shape[:-1]
        x = z.reshape(1, -1, self.feature_dim).expand(self.num_stages, -1, -1)
        hidden = self.activation(torch.baddbmm(self.hidden_bias, x, self.hidden_weight))
        for layer in range(self.num_layers - 1):
            hidden = self.activation(
                torch.baddbmm(self.inner_bias[layer], hidden, self.inner_weight[layer])
            )
        out = torch.baddbmm(self.out_bias, hidden, self.out_weight)  # (N, B, 1)
        return out.squeeze(-1).t().reshape(*lead, self.num_stages)

    def logits(self, z: torch.Tensor, stage: torch.Tensor) -> torch.Tensor:
        """Each sample's own stage's logit ``delta_{r}(z)``; ``0`` where ``r = N``.

        ``z`` has shape ``(..., feature_dim)``, ``stage`` the matching ``(...)`` integer
        stage rewards; the result has shape ``(...)``.
        """
        return self.pick(self.all_logits(z), stage)

    def pick(self, every: torch.Tensor, stage: torch.Tensor) -> torch.Tensor:
        """From :meth:`all_logits`' ``(..., N)``, each sample's own stage's column (``0`` where
        the stage is ``N``), so that one forward pass can serve both :meth:`loss_of` and the
        reward of another batch."""
        stage = torch.as_tensor(stage, device=every.device).long()
        index = stage.clamp(0, self.num_stages - 1).unsqueeze(-1)
        picked = every.gather(-1, index).squeeze(-1)
        return torch.where(stage >= self.num_stages, torch.zeros_like(picked), picked)

    def loss(self, z: torch.Tensor, stage: torch.Tensor, label: torch.Tensor) -> torch.Tensor:
        """Mean over the stages present in the batch of each discriminator's BCE.

        ``delta_k`` is scored on the samples with ``stage == k`` against the target
        ``label > k`` where ``label`` holds integer maximum stage labels ``s_t``
        (:func:`~stagegym.reward.stages.max_stage_labels`); a boolean ``label`` is taken as
        the target itself, a floating one as a soft target in ``[0, 1]``
        (:func:`~stagegym.reward.stages.stage_targets`). A stage with no samples in the
        batch is left out of the mean; a batch with none below ``N`` gives a zero loss
        (still attached to the graph, so ``backward()`` works).
        """
        return self.loss_of(self.all_logits(z), stage, label)

    def loss_of(
        self, every: torch.Tensor, stage: torch.Tensor, label: torch.Tensor
    ) -> torch.Tensor:
        """:meth:`loss` from :meth:`all_logits`' output ``every`` ``(..., N)``."""
        stage = torch.as_tensor(stage, device=every.device).long()
        label = torch.as_tensor(label, device=every.device)
        if label.shape != stage.shape or every.shape[:-1] != stage.shape:
            raise ValueError(
                "z, stage and label must share their batch shape; got "
                f"{tuple(every.shape[:-1])}, {tuple(stage.shape)}, {tuple(label.shape)}"
            )
        target = _as_target(label, stage)
        every = every.reshape(-1, self.num_stages)
        # one-hot over 0..N with the success column dropped: a sample at stage N trains nothing
        member = F.one_hot(stage.reshape(-1).clamp(0, self.num_stages), self.num_stages + 1)
        member = member[:, : self.num_stages].to(every.dtype)
        bce = F.binary_cross_entropy_with_logits(
            every, target.reshape(-1, 1).to(every.dtype).expand_as(every), reduction="none"
        )
        count = member.sum(0)
        per_stage = (bce * member).sum(0) / count.clamp(min=1.0)
        present = (count > 0).to(every.dtype)
        # masks instead of a Python check per stage: no device sync
        return (per_stage * present).sum() / present.sum().clamp(min=1.0)


def _linear_init(in_features: int, out_features: int) -> tuple[torch.Tensor, torch.Tensor]:
    """``nn.Linear(in, out)``'s initial ``(weight (out, in), bias (out,))``, same draws."""
    layer = nn.Linear(in_features, out_features)
    return layer.weight.detach(), layer.bias.detach()
