"""``Demo3Agent.update``'s numbers on a fixed seed, on each way it encodes a batch: the
metrics of the third update, as the agent computed them when they were recorded."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tiny_agent import TINY  # tests/demo3_agent is on sys.path (pytest prepend import mode)

from demo3_agent.agent import Demo3Agent
from demo3_agent.buffer import EpisodeBuffer, sample_stage_states
from demo3_agent.config import Demo3Config

#: the encoding paths: the discriminators on the observations (class-balanced batch), on
#: latents of that batch (detached: one encoder pass with the targets; or trained), on
#: latents of the world-model batch (the paper), and no discriminators
PATHS = {
    "obs_disc_batch": {"disc_gate": 1},
    "latent_disc_batch_detached": {"disc_gate": 1, "disc_input": "latent",
                                   "disc_encoder_grad": False},
    "latent_disc_batch_grad": {"disc_gate": 1, "disc_input": "latent", "disc_encoder_grad": True},
    "latent_on_batch_grad": {"schedule": "paper", "disc_gate": 1},
    "tdmpc2": {"mode": "tdmpc2"},
}  # fmt: skip
#: ``update``'s metrics (without ``train/``) at the third update
EXPECTED = {
    "obs_disc_batch": {
        "consistency_loss": 0.0148551,
        "disc_loss": 0.689409,
        "encoder_bc_loss": 0.726154,
        "grad_norm": 1.25013,
        "learned_reward": 0.0225625,
        "pi_bc_loss": 0.638867,
        "pi_loss": 0.638249,
        "pi_scale": 1.0,
        "reward_loss": 2.67869,
        "total_loss": 2.24821,
        "value_loss": 2.67678,
    },
    "latent_disc_batch_detached": {
        "consistency_loss": 0.0148551,
        "disc_loss": 0.690358,
        "encoder_bc_loss": 0.726154,
        "grad_norm": 1.24771,
        "learned_reward": 0.008415,
        "pi_bc_loss": 0.638867,
        "pi_loss": 0.638226,
        "pi_scale": 1.0,
        "reward_loss": 2.67835,
        "total_loss": 2.24909,
        "value_loss": 2.67635,
    },
    "latent_disc_batch_grad": {
        "consistency_loss": 0.014855,
        "disc_loss": 0.690358,
        "encoder_bc_loss": 0.726155,
        "grad_norm": 1.24807,
        "learned_reward": 0.00841554,
        "pi_bc_loss": 0.638867,
        "pi_loss": 0.638226,
        "pi_scale": 1.0,
        "reward_loss": 2.67835,
        "total_loss": 2.24908,
        "value_loss": 2.67635,
    },
    "latent_on_batch_grad": {
        "consistency_loss": 0.0148255,
        "disc_loss": 0.848015,
        "grad_norm": 1.45357,
        "learned_reward": 0.0678818,
        "pi_loss": -0.000621087,
        "pi_scale": 1.0,
        "reward_loss": 2.67851,
        "total_loss": 1.68004,
        "value_loss": 2.67663,
    },
    "tdmpc2": {
        "consistency_loss": 0.0148551,
        "encoder_bc_loss": 0.726154,
        "grad_norm": 1.24386,
        "pi_bc_loss": 0.638867,
        "pi_loss": 0.638233,
        "pi_scale": 1.0,
        "reward_loss": 2.67823,
        "total_loss": 1.55871,
        "value_loss": 2.67627,
    },
}


def _episode(rng: np.random.Generator) -> dict:
    states = rng.normal(size=(21, 10)).astype(np.float32)
    actions = np.tanh(2 * states[:-1, :3]).astype(np.float32)
    rewards = np.r_[np.zeros(8), np.ones(8), 2 * np.ones(4)]
    return {"obs": {"state": states}, "action": actions, "reward": rewards}


def _updates(overrides: dict, count: int = 3) -> tuple[list[dict[str, float]], Demo3Agent]:
    torch.manual_seed(0)
    cfg = Demo3Config(**{**TINY, **overrides})
    agent = Demo3Agent(cfg, {"state": (10,)}, 3, num_stages=2)
    buf = EpisodeBuffer(10**4, seed=0, disc_target=cfg.disc_target, disc_discount=0.9)
    buf.extend(_episode(np.random.default_rng(i)) for i in range(4))
    rng = np.random.default_rng(0)
    metrics = []
    for _ in range(count):
        balanced = cfg.learned_reward and cfg.disc_balanced
        disc = sample_stage_states([buf], 8, 2, rng) if balanced else None
        metrics.append(agent.update(buf.sample(16, 3), num_demo=8, disc_batch=disc))
    return metrics, agent


@pytest.mark.parametrize("path", sorted(PATHS))
def test_update_computes_the_recorded_numbers(path: str) -> None:
    metrics, _ = _updates(PATHS[path])
    got = {key.removeprefix("train/"): value for key, value in metrics[-1].items()}
    assert got == pytest.approx(EXPECTED[path], rel=2e-5, abs=1e-6)


def test_update_is_deterministic_on_a_seed() -> None:
    (first, a), (second, b) = _updates(PATHS["obs_disc_batch"]), _updates(PATHS["obs_disc_batch"])
    assert first == second
    for x, y in zip(a.model.state_dict().values(), b.model.state_dict().values(), strict=True):
        assert torch.equal(x, y)
