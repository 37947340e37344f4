"""How well a finished run's learned term ranks progress on the states its own planner
reaches, beside the held-out expert rollouts its evaluations score it on.

For each run folder: its checkpoint's agent plans ``--episodes`` fresh episodes (reset seeds
8,000,000 on, seen by no run) in the task with its dense reward, and the term the reward
targets read (``tanh(delta_k)`` of the reached state at its stage) is scored on them as
`stagegym reward quality` scores held-out rollouts (:func:`stagegym.reward.quality.
reward_quality`: per stage the pooled and time-partialled within-episode Spearman against
the dense reward, and the AUC for "this segment passes"); the task's own progress measure
(``stage_progress()``) is scored on the same states as the ceiling. Printed per run: those
figures, and the run's last held-out figures from its ``reward.csv``.

    python planner_quality.py RUN_DIR [RUN_DIR ...] [--episodes 10]
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np
import torch

from demo3_agent.evaluate import load_run, read_run_config
from stagegym import training
from stagegym.reward import quality as q


@torch.no_grad()
def planner_episodes(agent, env, episodes: int) -> list[q.HeldoutEpisode]:
    """``episodes`` fresh episodes of ``agent``'s planner in ``env`` (dense reward), each as
    a :class:`~stagegym.reward.quality.HeldoutEpisode` of the states it reached."""
    torch.manual_seed(0)
    out = []
    for i in range(episodes):
        seed = 8_000_000 + i
        obs, info = env.reset(seed=seed)
        rows, stages, dense, progress = [], [], [], []
        done, t = False, 0
        while not done:
            obs, reward, terminated, truncated, info = env.step(
                agent.act(obs, t0=t == 0, eval_mode=True)
            )
            rows.append(obs)
            stages.append(info["stage"])
            dense.append(float(reward))
            progress.append(env.unwrapped.stage_progress())
            done, t = terminated or truncated, t + 1
        out.append(
            q.HeldoutEpisode(
                obs={k: np.stack([r[k] for r in rows]) for k in agent.obs_keys},
                stage=np.asarray(stages, np.int64),
                dense=np.asarray(dense, np.float64),
                noise=0.0,
                seed=seed,
                success=bool(info.get("success", False)),
                progress=np.asarray(progress, np.float64),
            )
        )
    return out


def _figures(result: dict) -> str:
    return " | ".join(
        f"{s['pooled_rho']:+.2f} / {s['within_rho']:+.2f} / {s['auc']:.2f}"
        for s in result["stages"]
    )


def _heldout_line(run_dir: Path, num_stages: int) -> str:
    path = run_dir / "reward.csv"
    if not path.exists():
        return "-"
    with path.open() as f:
        last = list(csv.DictReader(f))[-1]
    return " | ".join(
        " / ".join(
            f"{float(last[f'reward/quality/stage{k}/{name}']):{fmt}}"
            for name, fmt in (("pooled_rho", "+.2f"), ("within_rho", "+.2f"), ("auc", ".2f"))
        )
        for k in range(num_stages)
    )


def probe(run_dir: Path, episodes: int) -> str:
    env = training.make_env(read_run_config(run_dir), reward_mode="dense")
    try:
        _, agent, state, _ = load_run(run_dir, env=env)
        rollouts = planner_episodes(agent, env, episodes)
    finally:
        env.close()
    n = agent.num_stages
    term = [np.tanh(agent._stage_logits(e.obs, e.stage)[1].numpy()) for e in rollouts]
    learned = q.reward_quality(term, rollouts, n)
    ceiling = q.reward_quality([e.progress for e in rollouts], rollouts, n)
    reached = np.mean([e.stage.max() for e in rollouts])
    return (
        f"{run_dir.name} (step {state['step']}; {learned['successes']}/{episodes} successes, "
        f"highest stage {reached:.1f})\n"
        f"  term on its planner's states:  {_figures(learned)}\n"
        f"  progress on the same states:   {_figures(ceiling)}\n"
        f"  term on the held-out rollouts: {_heldout_line(run_dir, n)}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--episodes", type=int, default=10)
    args = parser.parse_args()
    torch.set_num_threads(1)
    for run in args.runs:
        print(probe(run, args.episodes), flush=True)


if __name__ == "__main__":
    main()
