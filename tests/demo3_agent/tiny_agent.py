"""What the agent tests share: the smallest agent configuration that still trains."""

from __future__ import annotations

#: a few-thousand-parameter agent on the built-in task: seconds per test on one core
TINY = dict(
    task="StageGym/ToyPickPlace-v0",
    model_size="1M",
    latent_dim=32,
    mlp_dim=64,
    enc_dim=32,
    num_q=2,
    num_samples=16,
    num_elites=4,
    num_pi_trajs=4,
    iterations=2,
    batch_size=16,
    device="cpu",
)
