"""The wrapper's learner from 3 shipped demos + 8 episodes of a nearly random expert (random
actions at rates 0.8 / 0.9: mostly failing), 2,000 extra steps; variants bound the
discriminators' logits (label smoothing, a logit penalty, feature noise). Two seeds each.

    PYTHONPATH=. python fit_noisy_expert.py ToyPickPlace

Prints per variant and seed: stage 0 | stage 1 as pooled rho, within rho, AUC, and the share
of held-out states whose logit is beyond +-5."""

import sys
import time

import gymnasium as gym
import numpy as np
import torch

from stagegym.demos import load
from stagegym.reward import cli
from stagegym.reward import quality as q
from stagegym.reward.discriminators import StageDiscriminators
from stagegym.wrappers import DiscriminatorRewardWrapper

task = sys.argv[1]
heldout = q.heldout_rollouts(task, episodes=10, progress=False)
orig = StageDiscriminators.loss_of
variants = {
    "plain": {},
    "smooth0.05": {"smooth": 0.05},
    "smooth0.2": {"smooth": 0.2},
    "logitpen0.01": {"pen": 0.01},
    "logitpen0.1": {"pen": 0.1},
    "noise0.3": {"noise": 0.3},
}
orig_loss = StageDiscriminators.loss
out = {}
for name, v in variants.items():

    def loss_of(self, every, stage, label, _v=v):
        value = orig(
            self,
            every,
            stage,
            (label.float() * (1 - 2 * _v["smooth"]) + _v["smooth"]) if "smooth" in _v else label,
        )
        if "pen" in _v:
            value = value + _v["pen"] * every.pow(2).mean()
        return value

    def loss(self, z, stage, label, _v=v):
        if "noise" in _v and torch.is_grad_enabled():
            z = z + _v["noise"] * torch.randn_like(z)
        return self.loss_of(self.all_logits(z), stage, label)

    StageDiscriminators.loss_of = loss_of
    StageDiscriminators.loss = loss
    for seed in (0, 1):
        t = time.time()
        spec_id = f"StageGym/{task}-v0"
        expert, act = cli.expert_policy(spec_id)
        rng = np.random.default_rng(seed)
        env = gym.make(spec_id, **cli.plot_env_kwargs(expert.env_kwargs, "state", None))
        demos = load(spec_id, obs_mode="state", cameras=(), progress=False)[:3]
        w = DiscriminatorRewardWrapper(env, demos=demos, seed=seed, device="cpu")
        for i in range(8):
            cli._episode(
                w, expert, cli._noisy(act, (0.8, 0.9)[i % 2], rng, env.action_space), 10_000 + i
            )
        w.learner.update(2000)
        learner = w.learner
        logits = [learner.logits({k: e.obs[k] for k in learner.keys}, e.stage) for e in heldout]
        scores = [np.tanh(lg) for lg in logits]
        allv = np.concatenate(
            [lg[e.stage < learner.num_stages] for lg, e in zip(logits, heldout, strict=True)]
        )
        sat = float(np.mean(np.abs(allv) > 5))
        res = q.reward_quality(scores, heldout, learner.num_stages)
        row = [(s["pooled_rho"], s["within_rho"], s["auc"]) for s in res["stages"]]
        out[f"{name}/{seed}"] = {"stages": row, "saturated": sat}
        print(
            f"{name:13s} {seed}",
            " | ".join(f"{a:+.2f} {b:+.2f} {c:.2f}" for a, b, c in row),
            f"|logit|>5: {sat:.2f}",
            f"{time.time() - t:.0f}s",
            flush=True,
        )
