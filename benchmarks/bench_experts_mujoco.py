"""Success rates of the Meta-World, robosuite and Gymnasium-Robotics experts on our tasks.

Each expert runs ``--episodes`` seeded episodes (seeds 0..n-1) of the task's full horizon
(100 steps; FrankaKitchen 280) with state observations (the experts read privileged
simulator state; rendering does not change the physics). Printed per task: the success rate
at the last step (what a demo recorder keeps), the rate of episodes that reached success at
any step, the mean first step of success, and the rate of episodes that reached each stage
(``max_stage`` >= k, for k = 1..N).

    python benchmarks/bench_experts_mujoco.py [--episodes 50] [--only FrankaKitchen]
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

#: the backends whose experts this script measures (the MuJoCo ones)
BACKENDS = ("metaworld", "robosuite", "robotics")


def run(task_id: str, episodes: int) -> tuple[float, float, float, float, list[float]]:
    """Final success rate, success-at-any-step rate, mean first success step, seconds, and
    the rate of episodes that reached each stage 1..N."""
    env = gym.make(task_id, obs_mode="state", cameras=())
    expert = get_expert(task_id)
    final, reached, first, max_stage = [], [], [], []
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
            max_stage.append(info["max_stage"])
            if hit is not None:
                first.append(hit)
    finally:
        env.close()
    mean_first = float(np.mean(first)) if first else float("nan")
    stages = [
        float(np.mean(np.asarray(max_stage) >= k)) for k in range(1, env.unwrapped.num_stages + 1)
    ]
    seconds = time.perf_counter() - start
    return float(np.mean(final)), float(np.mean(reached)), mean_first, seconds, stages


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--only", default="", help="comma-separated task names")
    args = parser.parse_args()
    logging.getLogger("robosuite_logs").setLevel(logging.ERROR)
    names = set(filter(None, args.only.split(",")))
    rows = []
    for spec in TASKS.values():
        if spec.backend not in BACKENDS or (names and spec.name not in names):
            continue
        result = run(spec.id, args.episodes)
        rows.append((spec.name, get_expert(spec.id).name, *result))
        print(f"  {spec.name}: {result}", flush=True)
    print(f"\nexpert success over {args.episodes} seeded episodes (target >= 80 %)")
    header = (
        f"{'task':<24}{'expert':<28}{'final':>7}{'reached':>9}{'1st step':>10}{'s':>7}"
        "  stages reached (1..N)"
    )
    print(header)
    print("-" * len(header))
    for name, expert, final, reached, first, seconds, stages in rows:
        per_stage = " ".join(f"{rate:.0%}" for rate in stages)
        print(
            f"{name:<24}{expert:<28}{final:>6.0%}{reached:>9.0%}{first:>10.1f}{seconds:>7.0f}"
            f"  {per_stage}"
        )


if __name__ == "__main__":
    main()
