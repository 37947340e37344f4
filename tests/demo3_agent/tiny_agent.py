"""What the agent tests share: the smallest agent configuration that still trains."""

from __future__ import annotations

__all__ = ["TINY"]

#: a few thousand parameters: latent, MLP and encoder widths, two Q members
_NETWORKS = {"model_size": "1M", "latent_dim": 32, "mlp_dim": 64, "enc_dim": 32, "num_q": 2}
#: an MPPI search of a few dozen sequences
_PLANNER = {"num_samples": 16, "num_elites": 4, "num_pi_trajs": 4, "iterations": 2}

#: the tiny agent on the built-in task: seconds per test on one core (eager: no compilation)
TINY = {"task": "StageGym/ToyPickPlace-v0", **_NETWORKS, **_PLANNER, "batch_size": 16,
        "device": "cpu", "compile": False}  # fmt: skip
