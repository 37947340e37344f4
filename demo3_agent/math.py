"""Pure functions of the TD-MPC2 backbone: symlog, two-hot targets, squashed Gaussians.

Nothing here holds state; every function works on batched tensors of any leading shape.

Example:
    >>> import torch
    >>> x = torch.tensor([[-3.0], [0.0], [2.5]])
    >>> logits = torch.log(two_hot(x, -10, 10, 101) + 1e-12)  # a distribution as logits
    >>> torch.allclose(two_hot_inv(logits, -10, 10), x, atol=1e-4)
    True
"""

from __future__ import annotations

import math

import torch
from torch.nn import functional as F

__all__ = [
    "gaussian_logprob",
    "log_std",
    "soft_ce",
    "squash",
    "symexp",
    "symlog",
    "two_hot",
    "two_hot_inv",
]


def symlog(x: torch.Tensor) -> torch.Tensor:
    """``sign(x) * log(1 + |x|)``: compresses large magnitudes, keeps small ones."""
    return torch.sign(x) * torch.log1p(torch.abs(x))


def symexp(x: torch.Tensor) -> torch.Tensor:
    """The inverse of :func:`symlog`."""
    return torch.sign(x) * (torch.exp(torch.abs(x)) - 1)


def _bin_width(vmin: float, vmax: float, num_bins: int) -> float:
    return (vmax - vmin) / (num_bins - 1)


def two_hot(x: torch.Tensor, vmin: float, vmax: float, num_bins: int) -> torch.Tensor:
    """Two-hot encoding of ``symlog(x)`` over ``num_bins`` bins spanning ``[vmin, vmax]``.

    ``x`` has shape ``(..., 1)``; the result ``(..., num_bins)`` puts weight on the two bins
    around the value, so that :func:`two_hot_inv` recovers it exactly inside the range.
    """
    if num_bins <= 1:
        return symlog(x)
    width = _bin_width(vmin, vmax, num_bins)
    y = symlog(x).clamp(vmin, vmax).squeeze(-1)
    position = (y - vmin) / width
    lower = position.floor().clamp(0, num_bins - 1)
    upper_weight = position - lower
    lower = lower.long()
    upper = (lower + 1).clamp(max=num_bins - 1)
    out = torch.zeros(*y.shape, num_bins, device=x.device, dtype=x.dtype)
    out.scatter_(-1, lower.unsqueeze(-1), (1 - upper_weight).unsqueeze(-1))
    out.scatter_add_(-1, upper.unsqueeze(-1), upper_weight.unsqueeze(-1))
    return out


def two_hot_inv(logits: torch.Tensor, vmin: float, vmax: float) -> torch.Tensor:
    """The scalar value ``(..., 1)`` that a two-hot distribution's logits encode."""
    num_bins = logits.shape[-1]
    if num_bins <= 1:
        return symexp(logits)
    bins = torch.linspace(vmin, vmax, num_bins, device=logits.device, dtype=logits.dtype)
    expected = (F.softmax(logits, dim=-1) * bins).sum(-1, keepdim=True)
    return symexp(expected)


def soft_ce(logits: torch.Tensor, target: torch.Tensor, vmin: float, vmax: float) -> torch.Tensor:
    """Cross-entropy between ``logits`` and the two-hot encoding of scalar ``target``
    (``(..., 1)``); returns ``(..., 1)``."""
    target_dist = two_hot(target, vmin, vmax, logits.shape[-1])
    return -(target_dist * F.log_softmax(logits, dim=-1)).sum(-1, keepdim=True)


def log_std(x: torch.Tensor, low: float, high: float) -> torch.Tensor:
    """Map an unbounded output to a log standard deviation in ``[low, high]``."""
    return low + 0.5 * (high - low) * (torch.tanh(x) + 1)


def gaussian_logprob(eps: torch.Tensor, log_sigma: torch.Tensor) -> torch.Tensor:
    """Log density (summed over the last dim, kept) of ``mu + sigma * eps`` under
    ``N(mu, sigma)``."""
    residual = -0.5 * eps.pow(2) - log_sigma
    return (residual - 0.5 * math.log(2 * math.pi)).sum(-1, keepdim=True)


def squash(
    mu: torch.Tensor, pi: torch.Tensor, log_pi: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Apply ``tanh`` to a Gaussian sample and correct its log-probability."""
    mu = torch.tanh(mu)
    pi = torch.tanh(pi)
    log_pi = log_pi - torch.log(F.relu(1 - pi.pow(2)) + 1e-6).sum(-1, keepdim=True)
    return mu, pi, log_pi
