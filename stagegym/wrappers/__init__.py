"""Gymnasium wrappers for StageGym envs.

:class:`DiscriminatorRewardWrapper` (and its vector-env twin) turns the sparse stage reward
into DEMO3's learned dense stage reward; see :mod:`stagegym.wrappers.discriminator`. The
learner, its encoder and the device helpers live in :mod:`stagegym.reward` and
:mod:`stagegym.devices` and are re-exported here for older imports.
"""

from stagegym.devices import describe_device, resolve_device
from stagegym.reward.encoders import StageEncoder, default_encoder_keys
from stagegym.reward.learner import StageRewardLearner
from stagegym.wrappers.discriminator import (
    DiscriminatorRewardVectorWrapper,
    DiscriminatorRewardWrapper,
)

__all__ = [
    "DiscriminatorRewardVectorWrapper",
    "DiscriminatorRewardWrapper",
    "StageEncoder",
    "StageRewardLearner",
    "default_encoder_keys",
    "describe_device",
    "resolve_device",
]
