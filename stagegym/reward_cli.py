"""Re-export of :mod:`stagegym.reward.cli` (``stagegym reward plot``), kept so that
``from stagegym.reward_cli import learned_reward_rollouts`` still works."""

from stagegym.reward.cli import (
    add_parser,
    auto_demos,
    expert_policy,
    learned_reward_rollouts,
    plot_learned_reward,
)

__all__ = [
    "add_parser",
    "auto_demos",
    "expert_policy",
    "learned_reward_rollouts",
    "plot_learned_reward",
]
