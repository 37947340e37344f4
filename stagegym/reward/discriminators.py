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

from collections.abc import Mapping, Sequence
from typing import Any, TypeVar

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from stagegym.reward.stages import MAX_BETA, check_beta

__all__ = ["StageDiscriminators", "dense_reward", "restack_optimizer_state"]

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

    The ``N`` MLPs are stored stacked (``hidden_weight`` is ``(N, feature_dim, hidden_dim)``)
    and run as one batched matmul per layer, so their cost does not grow with ``N`` in
    kernel launches, and the loss is one masked reduction, no loop over stages. They are
    initialised with the draws, in the order, of ``N`` separate ``nn.Linear`` pairs, and a
    state dict in that older per-stage layout (``nets.{k}.0.weight``, ...) still loads.

    Args:
        feature_dim: size of ``z`` (e.g. the encoder's output).
        num_stages: ``N``, the number of stages counting success.
        hidden_dim: width of each MLP.
        activation: elementwise module class for the hidden layer.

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
        self.activation = activation()
        stages = [
            (_linear_init(feature_dim, hidden_dim), _linear_init(hidden_dim, 1))
            for _ in range(num_stages)
        ]
        # stored transposed, (in, out), so that the forward is baddbmm(bias, x, weight)
        self.hidden_weight = nn.Parameter(torch.stack([h[0].t() for h, _ in stages]))
        self.hidden_bias = nn.Parameter(torch.stack([h[1] for h, _ in stages]).unsqueeze(1))
        self.out_weight = nn.Parameter(torch.stack([o[0].t() for _, o in stages]))
        self.out_bias = nn.Parameter(torch.stack([o[1] for _, o in stages]).unsqueeze(1))
        self._register_load_state_dict_pre_hook(self._from_per_stage_layout)

    def extra_repr(self) -> str:
        return (
            f"feature_dim={self.feature_dim}, num_stages={self.num_stages}, "
            f"hidden_dim={self.hidden_dim}"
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
        out = torch.baddbmm(self.out_bias, hidden, self.out_weight)  # (N, B, 1)
        return out.squeeze(-1).t().reshape(*lead, self.num_stages)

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
        the target itself. A stage with no samples in the batch is left out of the mean; a
        batch with none below ``N`` gives a zero loss (still attached to the graph, so
        ``backward()`` works).
        """
        stage = torch.as_tensor(stage, device=z.device).long()
        label = torch.as_tensor(label, device=z.device)
        if label.shape != stage.shape or z.shape[:-1] != stage.shape:
            raise ValueError(
                "z, stage and label must share their batch shape; got "
                f"{tuple(z.shape)}, {tuple(stage.shape)}, {tuple(label.shape)}"
            )
        target = label if label.dtype == torch.bool else label > stage
        every = self.all_logits(z).reshape(-1, self.num_stages)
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

    def _from_per_stage_layout(
        self, state_dict: dict[str, torch.Tensor], prefix: str, *args: object
    ) -> None:
        """Convert a state dict saved with one ``nn.Sequential`` per stage, in place."""
        if not self.is_per_stage_layout(state_dict, prefix):
            return
        per_stage = [state_dict.pop(f"{prefix}nets.{k}.{key}")
                     for k in range(self.num_stages) for key in _PER_STAGE_KEYS]  # fmt: skip
        stacked = _stack_per_stage(per_stage, self.num_stages)
        for name, value in zip(_STACKED_NAMES, stacked, strict=True):
            state_dict[prefix + name] = value

    @staticmethod
    def is_per_stage_layout(state_dict: Mapping[str, Any], prefix: str = "") -> bool:
        """Whether ``state_dict`` holds discriminators in the earlier per-stage layout."""
        return prefix + "nets.0.0.weight" in state_dict


# the per-stage layout: nets.{k} = Sequential(Linear(D, H), activation, Linear(H, 1))
_PER_STAGE_KEYS = ("0.weight", "0.bias", "2.weight", "2.bias")
_STACKED_NAMES = ("hidden_weight", "hidden_bias", "out_weight", "out_bias")


def _stack_per_stage(tensors: Sequence[torch.Tensor], num_stages: int) -> list[torch.Tensor]:
    """Per-stage tensors ``[w1_0, b1_0, w2_0, b2_0, w1_1, ...]`` (``nn.Linear`` shapes, or
    anything shaped like them, e.g. Adam's moments) as the four stacked parameters."""
    if len(tensors) != 4 * num_stages:
        raise ValueError(
            f"expected 4 tensors per stage for {num_stages} stages, got {len(tensors)}"
        )
    slot = [tensors[i::4] for i in range(4)]
    return [
        torch.stack([w.t() for w in slot[0]]),
        torch.stack(list(slot[1])).unsqueeze(1),
        torch.stack([w.t() for w in slot[2]]),
        torch.stack(list(slot[3])).unsqueeze(1),
    ]


def restack_optimizer_state(
    state: Mapping[str, Any], group: int, num_stages: int, first: int = 0
) -> dict[str, Any]:
    """An optimiser state dict saved with per-stage discriminators, for the stacked ones.

    The discriminators' ``4 * num_stages`` parameters are positions ``first ...`` of param
    group ``group``; their per-parameter state (Adam's moments; the step count is shared)
    is stacked like the weights, and every parameter is renumbered. Returns a new dict.
    """
    groups = [dict(g, params=list(g["params"])) for g in state["param_groups"]]
    ids = groups[group]["params"][first : first + 4 * num_stages]
    if len(ids) != 4 * num_stages:
        raise ValueError(
            f"param group {group} has no {4 * num_stages} discriminator parameters from "
            f"position {first}"
        )
    old = state["state"]
    # the per-parameter state of the four stacked parameters (none before a first step)
    stacked: list[dict[str, Any]] = [{} for _ in _STACKED_NAMES]
    for key, value in old.get(ids[0], {}).items():
        if isinstance(value, torch.Tensor) and value.dim() > 0:
            moments = _stack_per_stage([old[i][key] for i in ids], num_stages)
            for slot, moment in zip(stacked, moments, strict=True):
                slot[key] = moment
        else:  # the step count, the same for every parameter of the group
            for slot in stacked:
                slot[key] = value
    # renumber: every parameter keeps its state, the 4N per-stage ones become 4
    entries = [[old.get(pid) for pid in g["params"]] for g in groups]
    entries[group][first : first + 4 * num_stages] = [slot or None for slot in stacked]
    new_state: dict[int, Any] = {}
    index = 0
    for g, states in zip(groups, entries, strict=True):
        g["params"] = list(range(index, index + len(states)))
        new_state.update({pid: st for pid, st in zip(g["params"], states, strict=True) if st})
        index += len(states)
    return {"state": new_state, "param_groups": groups}


def _linear_init(in_features: int, out_features: int) -> tuple[torch.Tensor, torch.Tensor]:
    """``nn.Linear(in, out)``'s initial ``(weight (out, in), bias (out,))``, same draws."""
    layer = nn.Linear(in_features, out_features)
    return layer.weight.detach(), layer.bias.detach()
