"""Re-export of :mod:`stagegym.reward.encoders`, the default encoder of the learned reward,
kept so that ``from stagegym.wrappers.encoders import StageEncoder`` still works."""

from stagegym.reward.encoders import StageEncoder, default_encoder_keys

__all__ = ["StageEncoder", "default_encoder_keys"]
