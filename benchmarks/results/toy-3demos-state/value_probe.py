"""How well a finished run's reward head and value fit the rewards they were trained on,
on the run's own latest online episodes.

For each run folder: its checkpoint's agent and its last ``--episodes`` online episodes.
Per step ``t`` the reward target the agent learned from (``r_t + beta tanh(delta(s'))``
with a learned reward, or its potential form, the stage reward ``r_t`` without), the reward
head's prediction, and the Q ensemble's mean against the discounted sum of the targets
from ``t`` on (steps at least ``--tail`` before the episode's end, so that the truncated
sum misses little).
Printed per run: the reward head's mean absolute error and the Spearman of its learned
part (prediction minus stage) with the target's below the last stage, the value's mean bias
and Spearman against that return, and the AUC with which the value at step ``--early`` ranks the
episodes that went on to succeed above the others.

    python value_probe.py RUN_DIR [RUN_DIR ...] [--episodes 40] [--planned 10]

With ``--planned N`` also N fresh episodes of each run's planner: the reward head's
prediction for the action it picks minus the target of the state reached, against the same
on the replay (a planner that exploits the head's errors picks what it overrates).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch
from scipy.stats import mannwhitneyu, spearmanr

from demo3_agent.agent import Demo3Agent
from demo3_agent.buffer import EpisodeBuffer
from demo3_agent.config import Demo3Config
from demo3_agent.evaluate import load_run, read_run_config
from demo3_agent.math import two_hot_inv
from stagegym import training
from stagegym.reward import potential_shaped_reward


@torch.no_grad()
def probe(run_dir: Path, episodes: int, tail: int, early: int, planned: int = 0) -> str:
    env = training.make_env(read_run_config(run_dir))
    try:
        cfg, agent, state, _ = load_run(run_dir, env=env)
        online = EpisodeBuffer.load_episodes(run_dir / "episodes")[-episodes:]
        replay_line, replay_optimism = _replay_fit(agent, cfg, online, tail, early)
        planner_line = _planner_optimism(agent, cfg, env, planned, replay_optimism)
    finally:
        env.close()
    return f"{run_dir.name} (step {state['step']}, {replay_line}{planner_line}"


def _fit(
    agent: Demo3Agent, cfg: Demo3Config, episode: dict
) -> tuple[np.ndarray, np.ndarray, torch.Tensor, torch.Tensor, np.ndarray]:
    """Per step of ``episode``: its stage reward, the target the run learned from, the
    latents (one more), the actions and the reward head's prediction for them."""
    obs = {k: torch.as_tensor(np.asarray(episode["obs"][k])) for k in agent.obs_keys}
    action = torch.as_tensor(np.asarray(episode["action"]), dtype=torch.float32)
    reward = np.asarray(episode["reward"], dtype=np.float64)
    reached = {k: np.asarray(episode["obs"][k])[1:] for k in agent.obs_keys}
    target = _targets(agent, cfg, episode, reached, reward)
    agent.model.eval()  # scoring the term leaves the model in training mode (dropout)
    z = agent.model.encode(obs).float()
    predicted = agent.model.reward_value(z[:-1], action).squeeze(-1).numpy()
    return reward, target, z, action, predicted


def _replay_fit(
    agent: Demo3Agent, cfg: Demo3Config, online: list[dict], tail: int, early: int
) -> tuple[str, np.ndarray]:
    """The replay's figures as text, and per step below the last stage the reward head's
    prediction minus the target (for the planner's comparison)."""
    errors, biases, values, returns, early_values, successes = [], [], [], [], [], []
    term_pairs, optimism = [], []
    for ep in online:
        reward, target, z, action, predicted = _fit(agent, cfg, ep)
        q = two_hot_inv(agent.model.Q(z[:-1], action), cfg.vmin, cfg.vmax)
        q = q.mean(0).squeeze(-1).numpy()
        discounted = np.zeros_like(target)
        running = 0.0
        for t in range(len(target) - 1, -1, -1):
            running = target[t] + agent.discount * running
            discounted[t] = running
        keep = slice(0, max(0, len(target) - tail))
        errors.append(np.abs(predicted - target))
        below = reward < agent.num_stages
        term_pairs.append(np.stack([predicted - reward, target - reward])[:, below])
        optimism.append((predicted - target)[below])
        biases.append(q[keep] - discounted[keep])
        values.append(q[keep])
        returns.append(discounted[keep])
        early_values.append(q[min(early, len(q) - 1)])
        successes.append(bool(reward[-1] >= agent.num_stages))
    values_all, returns_all = np.concatenate(values), np.concatenate(returns)
    early_values, successes = np.asarray(early_values), np.asarray(successes)
    predicted_term, target_term = np.concatenate(term_pairs, 1)
    term_rho = "-"
    if target_term.std() > 1e-6:
        term_rho = f"{spearmanr(predicted_term, target_term).statistic:+.2f}"
    auc = "-"
    if successes.any() and not successes.all():
        u = mannwhitneyu(early_values[successes], early_values[~successes]).statistic
        auc = f"{u / (successes.sum() * (~successes).sum()):.2f}"
    line = (
        f"{len(online)} episodes, {int(successes.sum())} successes): reward head |error| "
        f"{np.concatenate(errors).mean():.3f}, Spearman of its term with the target's "
        f"{term_rho} (target term std {target_term.std():.3f}); "
        f"value bias {np.concatenate(biases).mean():+.2f}, "
        f"Spearman with the return {spearmanr(values_all, returns_all).statistic:+.2f}; "
        f"AUC of the step-{early} value for success {auc}"
    )
    return line, np.concatenate(optimism)


def _planner_optimism(
    agent: Demo3Agent, cfg: Demo3Config, env, planned: int, on_replay: np.ndarray
) -> str:
    """``planned`` fresh episodes of the run's planner (reset seeds 8,000,000 on, seen by
    no run): how much more the reward head promises for the actions it picks than the
    reached states are given, against ``on_replay``, the same on the replay."""
    if not planned:
        return ""
    torch.manual_seed(0)
    on_plans, successes = [], 0
    for i in range(planned):
        obs, _ = env.reset(seed=8_000_000 + i)
        keys = agent.obs_keys
        record = {"obs": {k: [obs[k]] for k in keys}, "action": [], "reward": []}
        done, t = False, 0
        while not done:
            action = agent.act(obs, t0=t == 0, eval_mode=True)
            obs, reward, terminated, truncated, info = env.step(action)
            for k in keys:
                record["obs"][k].append(obs[k])
            record["action"].append(action)
            record["reward"].append(float(reward))
            done, t = terminated or truncated, t + 1
        successes += bool(info.get("success", False))
        rollout = {"obs": {k: np.stack(v) for k, v in record["obs"].items()},
                   "action": np.stack(record["action"]),
                   "reward": np.asarray(record["reward"])}  # fmt: skip
        reward, target, _, _, predicted = _fit(agent, cfg, rollout)
        on_plans.append((predicted - target)[reward < agent.num_stages])
    on_plans = np.concatenate(on_plans)
    return (
        f"\n  planner, {planned} fresh episodes ({successes} successes): reward head minus "
        f"target {on_plans.mean():+.3f} (replay {on_replay.mean():+.3f}), "
        f"above +0.1 in {np.mean(on_plans > 0.1):.0%} of steps "
        f"(replay {np.mean(on_replay > 0.1):.0%})"
    )


def _targets(
    agent: Demo3Agent, cfg: Demo3Config, episode: dict, reached: dict, reward: np.ndarray
) -> np.ndarray:
    """The reward targets the run learned from, per step of ``episode``."""
    if not cfg.learned_reward:
        return reward
    if cfg.term_shaping == "bonus":
        return agent.learned_reward(reached, reward)
    left = {k: np.asarray(episode["obs"][k])[:-1] for k in agent.obs_keys}
    stage_before = np.r_[0.0, reward[:-1]]
    logits_before = agent._stage_logits(left, stage_before)[1].numpy()
    logits = agent._stage_logits(reached, reward)[1].numpy()
    return potential_shaped_reward(stage_before, logits_before, reward, logits,
                                   agent.num_stages, cfg.beta, agent.discount)  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--tail", type=int, default=60)
    parser.add_argument("--early", type=int, default=10)
    parser.add_argument("--planned", type=int, default=0, help="fresh planner episodes")
    args = parser.parse_args()
    torch.set_num_threads(1)
    for run in args.runs:
        print(probe(run, args.episodes, args.tail, args.early, args.planned), flush=True)


if __name__ == "__main__":
    main()
