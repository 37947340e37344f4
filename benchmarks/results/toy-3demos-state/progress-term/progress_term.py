"""DEMO3 (or TD-MPC2) on ToyPickPlace with its learned term fixed from outside.

The discriminators' logits in the reward targets are replaced, the discriminators still
train, everything else (the gate, the schedule) is the method's default. ``TERM_SOURCE``:

- ``progress`` (default): a perfect term, ``r + beta * (1 - 2 tanh(5 d))`` with ``d`` the
  distance the next stage thresholds (gripper to block before the grasp, block to goal after
  it; :meth:`stagegym.core.StageEnv.stage_progress`), read from the ``state`` observation:
  each stage's part of the task's own dense reward, scaled into the stage band;
- ``fitted``: the reward wrapper's learner fitted offline as ``stagegym reward quality``
  fits it (the shipped demos plus 24 noisy-expert episodes, 2,000 updates, seeded with the
  run's seed): a term of the quality that learner measures, from data the agent never sees.

It answers: what would a learned term that tracks progress (exactly, or as well as the
fitted learner) be worth over MoDem?

Run: ``[TERM_SOURCE=fitted] python progress_term.py <demo3_agent.train arguments>`` (needs
``--obs state``, the ``cpu`` preset's default).
"""

from __future__ import annotations

import os
import sys

import torch

from demo3_agent import train
from demo3_agent.world_model import WorldModel

_LIMIT = 1.0 - 1e-6  # keeps atanh finite at d = 0


def progress_logits(stage: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
    """``atanh(1 - 2 tanh(5 d))`` per sample, ``d`` from the toy task's state layout
    (gripper 0:2, block 5:7, goal 7:9)."""
    gripper, block, goal = state[..., 0:2], state[..., 5:7], state[..., 7:9]
    distance = torch.where(
        stage == 0,
        torch.linalg.vector_norm(gripper - block, dim=-1),
        torch.linalg.vector_norm(block - goal, dim=-1),
    )
    return torch.atanh((1.0 - 2.0 * torch.tanh(5.0 * distance)).clamp(-_LIMIT, _LIMIT))


def fitted_logits(seed: int):
    """The logits of a wrapper learner fitted offline, as a function of (stage, obs)."""
    from stagegym.reward.cli import fit_wrapper

    torch.set_num_threads(1)
    wrapped = fit_wrapper("StageGym/ToyPickPlace-v0", train_episodes=24, updates=2000,
                          seed=seed, device="cpu")[0]  # fmt: skip
    learner = wrapped.learner

    def logits(stage: torch.Tensor, obs) -> torch.Tensor:
        state = obs["state"]
        # the agent hands its discriminators ``state`` alone; ``proprio`` is its first 5 values
        views = {"state": state, "proprio": state[..., :5]}
        flat = {k: views[k].reshape(-1, views[k].shape[-1]).cpu().numpy() for k in learner.keys}
        out = learner.logits(flat, stage.reshape(-1).cpu().numpy())
        return torch.as_tensor(out, dtype=torch.float32).reshape(stage.shape)

    return logits


if os.environ.get("TERM_SOURCE", "progress") == "fitted":
    argv = sys.argv[1:]
    _fitted = fitted_logits(int(argv[argv.index("--seed") + 1]) if "--seed" in argv else 1)

    def _term(stage, obs):
        return _fitted(stage, obs).to(stage.device)
else:

    def _term(stage, obs):
        return progress_logits(stage, obs["state"].float()).to(torch.float32)


def _disc_logits(self, stage, z=None, obs=None):
    return _term(stage, obs)


def _disc_loss_and_logits(self, stage, target, z=None, obs=None):
    loss = WorldModel.disc_loss(self, stage, target, z, obs)
    return loss, _disc_logits(self, stage, z, obs)


WorldModel.disc_logits = _disc_logits
WorldModel.disc_loss_and_logits = _disc_loss_and_logits

if __name__ == "__main__":
    raise SystemExit(train.main(sys.argv[1:]))
