"""Gymnasium wrappers for StageGym envs.

:class:`DiscriminatorRewardWrapper` (and its vector-env twin) turns the sparse stage reward
into DEMO3's learned dense stage reward; see :mod:`stagegym.wrappers.discriminator`. The
learner and its encoder live in :mod:`stagegym.reward`.
"""

from stagegym.wrappers.discriminator import (
    DiscriminatorRewardVectorWrapper,
    DiscriminatorRewardWrapper,
)

__all__ = [
    "DiscriminatorRewardVectorWrapper",
    "DiscriminatorRewardWrapper",
]
