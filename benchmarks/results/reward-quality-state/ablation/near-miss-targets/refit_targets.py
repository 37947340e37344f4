"""Refit a DEMO3 run's discriminators on what the run had at a step (its demos and first E
replay episodes, RUN/episodes/*.npz), with other targets for the states of segments that do
not pass (the near-misses), and score them on the held-out rollouts of
`stagegym reward quality`. Two initialisations each.

    PYTHONPATH=. python refit_targets.py RUN E U plain,demoonly,negw0.1,knn0.5,...

Variants: `plain` (as the agent trains them), `demoonly` (no replay episodes), `negwW`
(failing states weighted W in the loss), `knnS` (a failing state's target is the largest
target of a passing state of its stage, times exp(-d^2 / 2 S^2) with d their distance in the
discriminators' standardised input), `knnbS` (the same with the batch's
passing states of the stage as the pool), `censorG` (a failing state's steps to
the next stage are censored by the episode's end: a one-sided loss above G ** steps left),
`tdG` (failing targets bootstrapped: G x the
discriminator's own sigmoid on the next state, no gradient through it).

Prints per variant and seed: stage 0 | stage 1 as pooled rho, within rho, AUC, and the share
of held-out states whose logit is beyond +-5 (tanh saturated)."""

import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from demo3_agent.agent import Demo3Agent
from demo3_agent.buffer import EpisodeBuffer, sample_stage_states
from demo3_agent.evaluate import read_run_config
from demo3_agent.trainer import agent_obs_shapes, load_demos
from stagegym import training
from stagegym.reward import quality as q

torch.set_num_threads(1)
run, E, U = Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
names = sys.argv[4].split(",")
cfg = read_run_config(run)
env = training.make_env(cfg)
shapes, adim, N = agent_obs_shapes(env, cfg), env.action_space.shape[0], env.unwrapped.num_stages
heldout = q.heldout_rollouts(cfg.task, episodes=10, progress=False)
keys = list(shapes)


def parse(name):
    for prefix in ("negw", "knnb", "knn", "td", "censor"):
        if name.startswith(prefix):
            return prefix, float(name[len(prefix) :])
    return name, None


def episodes_of(E):
    out = []
    for i in range(E):
        z = np.load(run / "episodes" / f"episode_{i:06d}.npz")
        out.append(
            {"obs": {k: z[f"obs/{k}"] for k in keys}, "action": z["action"], "reward": z["reward"]}
        )
    return out


replay_eps = episodes_of(E)
for name in names:
    kind, arg = parse(name)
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
        for ep in [] if kind == "demoonly" else replay_eps:
            replay.add(ep)
            agent.observe(ep["obs"])
        buffers = [demo_buf, replay]
        if kind == "censor":
            # a segment that never passes is cut by the episode's end: its steps to the next
            # stage are more than the steps left, so its target is at most discount ** left
            for b in buffers:
                for ep in b._episodes:
                    T = len(ep["reward"])
                    failing = ep["stage_label"] <= ep["reward"]
                    left = T - np.arange(T)
                    bound = (arg**left).astype(np.float32)
                    ep["stage_target"] = np.where(failing, bound, ep["stage_target"])

        def feats_of(obs, m=m):
            rows = torch.zeros(len(obs[keys[0]]), dtype=torch.long)
            return m._disc_features(rows, None, {k: torch.as_tensor(obs[k]) for k in keys})

        if kind == "knn":
            # every passing state of each stage, with its target, in the standardised input
            pool = {}
            for k in range(N):
                rows, tg = [], []
                for b in buffers:
                    for ep in b._episodes:
                        st, target = ep["reward"], ep["stage_target"]
                        sel = (st == k) & (target > 0)
                        rows.append({key: ep["obs"][key][1:][sel] for key in keys})
                        tg.append(target[sel])
                obs = {key: np.concatenate([r[key] for r in rows]) for key in keys}
                with torch.no_grad():
                    pool[k] = (feats_of(obs), torch.as_tensor(np.concatenate(tg)))
        opt = torch.optim.Adam(m.disc_parameters(), lr=cfg.disc_lr)
        rng = np.random.default_rng(seed)
        for _ in range(U):
            db = sample_stage_states(buffers, cfg.disc_examples_per_class, N, rng)
            obs = {k: torch.as_tensor(db[k]) for k in keys}
            st = torch.as_tensor(db["stage"]).long()
            tg = torch.as_tensor(db["target"])
            failing = ~torch.as_tensor(db["label"])
            feats = m._disc_features(st, None, obs)
            every = m.discriminators.all_logits(feats)
            logit = m.discriminators.pick(every, st)
            weight = torch.ones_like(tg)
            if kind == "negw":
                weight = torch.where(failing, torch.full_like(tg, arg), weight)
            elif kind == "knn":
                with torch.no_grad():
                    new = tg.clone()
                    for k in range(N):
                        rows = torch.nonzero(failing & (st == k)).flatten()
                        if len(rows) and len(pool[k][0]):
                            d2 = torch.cdist(feats[rows].detach(), pool[k][0]).pow(2)
                            kernel = torch.exp(-d2 / (2 * arg**2)) * pool[k][1]
                            new[rows] = kernel.max(1).values
                    tg = new
            elif kind == "knnb":
                # the same, with the batch's own passing states of the stage as the pool
                with torch.no_grad():
                    new, z = tg.clone(), feats.detach()
                    for k in range(N):
                        rows = torch.nonzero(failing & (st == k)).flatten()
                        pos = torch.nonzero(~failing & (st == k)).flatten()
                        if len(rows) and len(pos):
                            d2 = torch.cdist(z[rows], z[pos]).pow(2)
                            new[rows] = (torch.exp(-d2 / (2 * arg**2)) * tg[pos]).max(1).values
                    tg = new
            elif kind == "censor":
                # one-sided on failing states: only a prediction above the bound is wrong
                above = torch.sigmoid(logit.detach()) > tg
                weight = torch.where(failing & ~above, torch.zeros_like(tg), weight)
            elif kind == "td":
                raise SystemExit("td: needs next states; not in this probe")
            loss = F.binary_cross_entropy_with_logits(logit, tg, reduction="none") * weight
            loss = loss.sum() / weight.sum()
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
