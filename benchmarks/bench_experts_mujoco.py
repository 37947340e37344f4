"""Success rates of the Meta-World and robosuite experts on our versions of the tasks.

Each expert runs ``--episodes`` seeded episodes (seeds 0..n-1) of the full 100-step horizon
with state observations (the experts read privileged simulator state; rendering does not
change the physics). Printed per task: the success rate at the last step (what a demo
recorder keeps), the rate of episodes that reached success at any step, and the mean first
step of success.

    python benchmarks/bench_experts_mujoco.py [--episodes 50] [--only RobosuiteLift]
"""

from __future__ import annotations

import argparse
import logging
import time

import gymnasium as gym
import numpy as np

import stagegym  # noqa: F401  (registers the tasks)
from stagegym.experts import get_expert
from stagegym.specs import TASKS


def run(task_id: str, episodes: int) -> tuple[float, float, float, float]:
    env = gym.make(task_id, obs_mode="state", cameras=())
    expert = get_expert(task_id)
    final, reached, first = [], [], []
    start = time.perf_counter()
    try:
        for seed in range(episodes):
            obs, info = env.reset(seed=seed)
            expert.reset(env.unwrapped)
            hit = None
            for t in range(env.unwrapped.horizon):
                obs, _, _, _, info = env.step(expert.act(env.unwrapped, obs))
                if hit is None and info["success"]:
                    hit = t + 1
            final.append(info["success"])
            reached.append(hit is not None)
            if hit is not None:
                first.append(hit)
    finally:
        env.close()
    mean_first = float(np.mean(first)) if first else float("nan")
    return float(np.mean(final)), float(np.mean(reached)), mean_first, time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--only", default="", help="comma-separated task names")
    args = parser.parse_args()
    logging.getLogger("robosuite_logs").setLevel(logging.ERROR)
    names = set(filter(None, args.only.split(",")))
    rows = []
    for spec in TASKS.values():
        if spec.backend not in ("metaworld", "robosuite") or (names and spec.name not in names):
            continue
        result = run(spec.id, args.episodes)
        rows.append((spec.name, get_expert(spec.id).name, *result))
        print(f"  {spec.name}: {result}", flush=True)
    print(f"\nexpert success over {args.episodes} seeded episodes (target >= 80 %)")
    header = f"{'task':<24}{'expert':<28}{'final':>7}{'reached':>9}{'1st step':>10}{'s':>7}"
    print(header)
    print("-" * len(header))
    for name, expert, final, reached, first, seconds in rows:
        print(f"{name:<24}{expert:<28}{final:>6.0%}{reached:>9.0%}{first:>10.1f}{seconds:>7.0f}")


if __name__ == "__main__":
    main()
