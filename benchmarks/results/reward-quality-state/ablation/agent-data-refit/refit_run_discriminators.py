"""Refit a DEMO3 run's discriminators alone on what the run had at a step: its demos and its
first E replay episodes (RUN/episodes/*.npz), U updates of the batches the agent takes, and
score them on the held-out rollouts of `stagegym reward quality`. Variants bound what the
discriminators can memorise (label smoothing, a logit penalty, feature noise, weight decay,
uniform batches, smaller balanced batches, noise on the positives only, E
+ n uniformly random episodes, E + n open-loop replays of the demos with Gaussian action
noise of std 0.1 / 0.2 / 0.4 in turn, the replay episodes cut after their last stage
transition); two initialisations each.

    PYTHONPATH=. python refit_run_discriminators.py RUN E U plain,uniform,noise0.3,...

Prints per variant and seed: stage 0 | stage 1 as pooled rho, within rho, AUC, and the share
of held-out states whose logit is beyond +-5 (tanh saturated)."""

import dataclasses
import sys
import time
from pathlib import Path

import numpy as np
import torch

from demo3_agent.agent import Demo3Agent
from demo3_agent.buffer import EpisodeBuffer, sample_stage_states
from demo3_agent.evaluate import read_run_config
from demo3_agent.trainer import agent_obs_shapes, load_demos
from stagegym import training
from stagegym.reward import quality as q
from stagegym.reward.discriminators import StageDiscriminators

torch.set_num_threads(1)
run, E, U = Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
names = sys.argv[4].split(",")
cfg = dataclasses.replace(read_run_config(run), term_tau=1.0)  # score the trained ones
env = training.make_env(cfg)
shapes, adim, N = agent_obs_shapes(env, cfg), env.action_space.shape[0], env.unwrapped.num_stages
heldout = q.heldout_rollouts(cfg.task, episodes=10, progress=False)
keys = list(shapes)
REPLAY_NOISE = (0.1, 0.2, 0.4)  # Gaussian action noise of the demo replays, in turn
source_demos = training.load_demos(cfg, progress=False)


def uniform_action(rng):
    return rng.uniform(env.action_space.low, env.action_space.high).astype(np.float32)


def noisy_replay(demo, t, std, rng):
    """The demo's action at step t (open loop from its seed) plus Gaussian noise of ``std``,
    clipped to the action space; random once the demo's actions run out."""
    if t >= len(demo.actions):
        return uniform_action(rng)
    noisy = np.asarray(demo.actions[t]) + std * rng.standard_normal(env.action_space.shape)
    return np.clip(noisy, env.action_space.low, env.action_space.high).astype(np.float32)


def collect(act, episode_seed):
    o, _ = env.reset(seed=int(episode_seed))
    obs_rows, acts, rews = [o], [], []
    done = False
    while not done:
        a = act(len(acts), o)
        o, _, term, trunc, info = env.step(a)
        obs_rows.append(o)
        acts.append(a)
        rews.append(info["stage"])
        done = term or trunc
    return {
        "obs": {k: np.stack([x[k] for x in obs_rows]) for k in keys},
        "action": np.stack(acts),
        "reward": np.asarray(rews, np.float32),
    }


def up_to_last_pass(ep):
    """``ep`` cut after its last stage transition (``None`` if it never passes a stage): the
    states of a segment that never passes are left out."""
    rises = np.flatnonzero(np.diff(np.concatenate([[0.0], ep["reward"]])) > 0)
    if not len(rises):
        return None
    end = int(rises[-1]) + 1
    return {
        "obs": {k: o[: end + 1] for k, o in ep["obs"].items()},
        "action": ep["action"][:end],
        "reward": ep["reward"][:end],
    }


orig_loss_of = StageDiscriminators.loss_of
VARIANTS = {
    "plain": {},
    "smooth0.1": {"smooth": 0.1},
    "pen0.01": {"pen": 0.01},
    "noise0.3": {"noise": 0.3},
    "noise1.0": {"noise": 1.0},
    "wd0.01": {"wd": 0.01},
    "uniform": {"uniform": True},
    "per16": {"per": 16},
    "posnoise0.3": {"posnoise": 0.3},
    "posnoise1.0": {"posnoise": 1.0},
    "random10": {"random": 10},
    "random30": {"random": 30},
    "passing": {"passing": True},
    "passing+random10": {"passing": True, "random": 10},
    "passing+random30": {"passing": True, "random": 30},
    "replays10": {"replays": 10},
    "replays30": {"replays": 30},
}
for name in names:
    v = VARIANTS[name]

    def loss_of(self, every, stage, label, _v=v):
        if "smooth" in _v:
            label = label.float() * (1 - 2 * _v["smooth"]) + _v["smooth"]
        out = orig_loss_of(self, every, stage, label)
        return out + _v["pen"] * every.pow(2).mean() if "pen" in _v else out

    StageDiscriminators.loss_of = loss_of
    for seed in (0, 1):
        t = time.time()
        torch.manual_seed(seed)
        agent = Demo3Agent(cfg, shapes, adim, N)
        m = agent.model
        labels = {
            "disc_window": cfg.disc_window,
            "disc_target": cfg.disc_target,
            "disc_discount": cfg.disc_progress_discount,
        }
        demo_buf = EpisodeBuffer(10**9, seed=seed, keys=keys, **labels)
        replay = EpisodeBuffer(10**9, seed=seed + 1, keys=keys, **labels)
        demos = load_demos(cfg, keys, None)
        demo_buf.extend(demos)
        replay.extend(demos)
        for d in demos:
            agent.observe(d["obs"])

        def add_episode(ep, replay=replay, agent=agent):
            replay.add(ep)
            agent.observe(ep["obs"])

        for i in range(E):
            z = np.load(run / "episodes" / f"episode_{i:06d}.npz")
            ep = {
                "obs": {k: z[f"obs/{k}"] for k in keys},
                "action": z["action"],
                "reward": z["reward"],
            }
            if v.get("passing"):
                ep = up_to_last_pass(ep)
            if ep is not None:
                add_episode(ep)
        if v.get("random"):
            arng = np.random.default_rng(100 + seed)
            for i in range(v["random"]):
                add_episode(collect(lambda t, o, g=arng: uniform_action(g), 20_000 + i))
        if v.get("replays"):
            arng = np.random.default_rng(200 + seed)
            for i in range(v["replays"]):
                demo = source_demos[i % len(source_demos)]
                std = REPLAY_NOISE[i % len(REPLAY_NOISE)]
                add_episode(
                    collect(lambda t, o, d=demo, n=std, g=arng: noisy_replay(d, t, n, g), demo.seed)
                )
        opt = torch.optim.Adam(m.disc_parameters(), lr=cfg.disc_lr, weight_decay=v.get("wd", 0.0))
        rng = np.random.default_rng(seed)
        per = v.get("per", cfg.disc_examples_per_class)
        for _ in range(U):
            if v.get("uniform"):
                b = replay.sample(cfg.batch_size, 1)
                obs = {k: torch.as_tensor(b[k][:, 1]) for k in keys}
                st = torch.as_tensor(b["reward"][:, 0]).long()
                tg = torch.as_tensor(b["stage_target"][:, 0])
            else:
                db = sample_stage_states([demo_buf, replay], per, N, rng)
                obs = {k: torch.as_tensor(db[k]) for k in keys}
                st = torch.as_tensor(db["stage"]).long()
                tg = torch.as_tensor(db["target"])
            if "posnoise" in v:
                feats = m.disc_encoder({k: obs[k] for k in m.disc_encoder.keys})
                pos = (tg > 0).float().unsqueeze(-1)
                feats = feats + v["posnoise"] * pos * torch.randn_like(feats)
                loss = m.discriminators.loss(feats, st, tg)
            elif "noise" in v:
                feats = m.disc_encoder({k: obs[k] for k in m.disc_encoder.keys})
                feats = feats + v["noise"] * torch.randn_like(feats)
                loss = m.discriminators.loss(feats, st, tg)
            else:
                loss = m.disc_loss(st, tg, None, obs)
            opt.zero_grad()
            loss.backward()
            opt.step()
        logits = [
            agent._stage_logits({k: e.obs[k] for k in keys}, e.stage)[1].numpy() for e in heldout
        ]
        scores = [np.tanh(lg) for lg in logits]
        allv = np.concatenate([lg[e.stage < N] for lg, e in zip(logits, heldout, strict=True)])
        res = q.reward_quality(scores, heldout, N)
        row = [(s["pooled_rho"], s["within_rho"], s["auc"]) for s in res["stages"]]
        print(
            f"E={E} U={U} {name:10s} {seed}",
            " | ".join(f"{a:+.2f} {b:+.2f} {c:.2f}" for a, b, c in row),
            f"|logit|>5: {np.mean(np.abs(allv) > 5):.2f}",
            f"{time.time() - t:.0f}s",
            flush=True,
        )
