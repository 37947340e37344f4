"""Gymnasium wrappers for StageGym envs.

:class:`DiscriminatorRewardWrapper` (and its vector-env twin) turns the sparse stage reward
into DEMO3's learned dense stage reward; see :mod:`stagegym.wrappers.discriminator`.
"""

from stagegym.wrappers.discriminator import (
    DiscriminatorRewardVectorWrapper,
    DiscriminatorRewardWrapper,
    StageRewardLearner,
    describe_device,
    resolve_device,
)
from stagegym.wrappers.encoders import StageEncoder, default_encoder_keys

__all__ = [
    "DiscriminatorRewardVectorWrapper",
    "DiscriminatorRewardWrapper",
    "StageEncoder",
    "StageRewardLearner",
    "default_encoder_keys",
    "describe_device",
    "resolve_device",
]
