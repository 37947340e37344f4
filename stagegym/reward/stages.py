"""Stage labels and the stage-band bound of the learned reward, without importing torch.

The demo tools label episodes with :func:`max_stage_labels` and configs check ``beta`` with
:func:`check_beta`; both stay importable without torch (a torch tensor is still accepted
once torch is loaded, since only then can one exist).

Example:
    >>> import numpy as np
    >>> max_stage_labels(np.array([0, 1, 0, 0, 2, 1]))
    array([2, 2, 2, 2, 2, 1])
    >>> check_beta(MAX_BETA) == 1 / 3
    True
"""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, TypeVar

import numpy as np

if TYPE_CHECKING:
    import torch

__all__ = [
    "MAX_BETA",
    "TARGETS",
    "check_beta",
    "max_stage_labels",
    "stage_targets",
    "steps_to_next_stage",
]

#: the largest ``beta`` for which the stage bands ``[k - beta, k + beta]`` cannot overlap
MAX_BETA = 1.0 / 3.0

ArrayT = TypeVar("ArrayT", "np.ndarray", "torch.Tensor")


def check_beta(beta: float) -> float:
    """Return ``beta`` as a float, or raise ``ValueError`` if it is outside ``[0, 1/3]``.

    Example:
        >>> check_beta(0.25)
        0.25
        >>> check_beta(0.5)
        Traceback (most recent call last):
        ...
        ValueError: beta must be in [0, 1/3] so that stage rewards never overlap (stage k's band is [k - beta, k + beta]); got beta=0.5
    """  # noqa: E501
    beta = float(beta)
    # a little slack so that beta=1/3 computed in another precision is still accepted
    if not (0.0 <= beta <= MAX_BETA + 1e-9):
        raise ValueError(
            "beta must be in [0, 1/3] so that stage rewards never overlap "
            f"(stage k's band is [k - beta, k + beta]); got beta={beta:g}"
        )
    return beta


def max_stage_labels(rewards: ArrayT) -> ArrayT:
    """Maximum stage labels ``s_t = max_{t' >= t} r_{t'}`` along the last axis.

    ``rewards`` is one trajectory's stage rewards, shape ``(T,)``, or a batch ``(B, T)`` (any
    leading dims), as a numpy array or a torch tensor; the result has the same type, shape and
    dtype. A batch of trajectories of different lengths may be right-padded with ``0`` (or any
    value no larger than the smallest stage): padding after the end never raises a label.

    Example:
        >>> max_stage_labels(np.array([[0, 2, 1], [1, 0, 0]]))
        array([[2, 2, 1],
               [1, 0, 0]])
        >>> import torch
        >>> max_stage_labels(torch.tensor([0, 1, 0]))
        tensor([1, 1, 0])
    """
    torch = sys.modules.get("torch")  # without torch loaded, no tensor can be passed
    if torch is not None and isinstance(rewards, torch.Tensor):
        if rewards.ndim == 0:
            raise ValueError("max_stage_labels needs at least one time axis, got a scalar")
        flipped = torch.flip(rewards, dims=(-1,))
        return torch.flip(torch.cummax(flipped, dim=-1).values, dims=(-1,))
    arr = np.asarray(rewards)
    if arr.ndim == 0:
        raise ValueError("max_stage_labels needs at least one time axis, got a scalar")
    return np.flip(np.maximum.accumulate(np.flip(arr, -1), axis=-1), -1).copy()


def steps_to_next_stage(rewards: np.ndarray) -> np.ndarray:
    """For each step ``t`` of one trajectory's stage rewards ``(T,)``: ``t' - t`` for the first
    later step ``t'`` whose reward is higher than ``r_t`` (the episode passes ``t``'s stage
    ``t' - t`` steps on), or ``T`` (never within the trajectory).

    With :func:`max_stage_labels` it tells the states just before a stage transition from
    the earlier ones of the same trajectory, which are labelled alike (``s_t > r_t``).

    Example:
        >>> steps_to_next_stage(np.array([0, 0, 1, 0, 2, 2]))
        array([2, 1, 2, 1, 6, 6])
    """
    reward = np.asarray(rewards).astype(np.int64)
    if reward.ndim != 1:
        raise ValueError(f"steps_to_next_stage takes one trajectory (T,), got {reward.shape}")
    steps = len(reward)
    out = np.full(steps, steps, np.int64)
    if steps == 0:
        return out
    # scanning backwards, first_after[s]: the earliest later step with reward s
    first_after = np.full(int(reward.max()) + 1, -1, np.int64)
    for t in range(steps - 1, -1, -1):
        later = first_after[reward[t] + 1 :]
        later = later[later >= 0]
        if len(later):
            out[t] = int(later.min()) - t
        first_after[reward[t]] = t
    return out


#: the discriminator targets (:func:`stage_targets`): ``progress`` (the default) or the
#: paper's ``max_stage``
TARGETS = ("progress", "max_stage")


def stage_targets(
    rewards: np.ndarray, target: str = "progress", discount: float = 0.9
) -> np.ndarray:
    """The stage discriminators' training targets in ``[0, 1]`` for one trajectory ``(T,)``.

    ``max_stage`` is the paper's: ``1`` where the trajectory later leaves the step's stage
    (``s_t > r_t``, :func:`max_stage_labels`), else ``0``. ``progress`` discounts those
    positives by how far the transition is: ``discount ** (d_t - 1)`` with ``d_t`` the steps
    to it (:func:`steps_to_next_stage`), so ``1`` on the step just before it and ``0`` where
    the trajectory never leaves the stage. Trained with BCE, a discriminator then estimates
    ``E[discount ** (d - 1)]``, which rises as a state nears the next stage, not only
    whether its trajectory gets there.

    Example:
        >>> stage_targets(np.array([0, 0, 1, 1, 2]), discount=0.5)
        array([0.5, 1. , 0.5, 1. , 0. ], dtype=float32)
        >>> stage_targets(np.array([0, 0, 1, 1, 2]), "max_stage")
        array([1., 1., 1., 1., 0.], dtype=float32)
        >>> stage_targets(np.array([0, 1, 0, 0]), discount=0.5)  # the last two never leave 0
        array([1., 0., 0., 0.], dtype=float32)
    """
    reward = np.asarray(rewards).astype(np.int64)
    positive = max_stage_labels(reward) > reward
    if target == "max_stage":
        return positive.astype(np.float32)
    if target != "progress":
        raise ValueError(f"target must be one of {TARGETS}, got {target!r}")
    if not 0.0 < discount <= 1.0:
        raise ValueError(f"the progress discount must be in (0, 1], got {discount}")
    steps = steps_to_next_stage(reward)
    return np.where(positive, float(discount) ** (steps - 1.0), 0.0).astype(np.float32)
