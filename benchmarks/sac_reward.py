"""SB3 SAC on a real StageGym task through DiscriminatorRewardWrapper, beside plain SAC.

Trains SAC (``MultiInputPolicy``) for ``--steps`` env steps twice with the same seed: on
the sparse stage reward and on the learned dense reward (the task's demos + the episodes SAC
collects). Prints wall time per 1k steps and its ratio, the learner's updates, loss and
per-stage accuracy, the learned term's range, and the episodes' highest stages. A few
thousand steps show that it runs and what it costs, not that SAC solves the task.

Run: ``python benchmarks/sac_reward.py [--task MetaWorldAssembly] [--steps 3000]``.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback

import stagegym  # noqa: F401  (registers the tasks)
from stagegym.specs import get_spec
from stagegym.wrappers import DiscriminatorRewardWrapper


class _Episodes(BaseCallback):
    """Collects each finished episode's max stage and the learned terms seen."""

    def __init__(self) -> None:
        super().__init__()
        self.max_stages: list[int] = []
        self.learned: list[float] = []

    def _on_step(self) -> bool:
        for info, done in zip(self.locals["infos"], self.locals["dones"], strict=True):
            if "learned_reward" in info:
                self.learned.append(info["learned_reward"])
            if done:
                self.max_stages.append(int(info["max_stage"]))
        return True


def _demos(task: str, env: gym.Env, n: int) -> Any:
    from stagegym.reward.cli import auto_demos, expert_policy

    expert, act = expert_policy(task)
    demos = auto_demos(task, env, expert, act, seed=0)
    return [demos[i] for i in range(min(n, len(demos)))]


def run(task: str, steps: int, wrapped: bool, demos: Any, seed: int) -> dict[str, Any]:
    env = gym.make(task, obs_mode="state", cameras=())
    if wrapped:
        env = DiscriminatorRewardWrapper(env, demos=demos, seed=seed, device="cpu")
    model = SAC(
        "MultiInputPolicy",
        env,
        learning_starts=500,
        batch_size=256,
        buffer_size=steps,
        seed=seed,
        device="cpu",
        verbose=0,
    )
    callback = _Episodes()
    start = time.perf_counter()
    model.learn(total_timesteps=steps, callback=callback)
    seconds = time.perf_counter() - start
    out: dict[str, Any] = {"seconds": seconds, "max_stages": callback.max_stages}
    if wrapped:
        learner = env.learner
        out.update(
            updates=learner.num_updates,
            stats=learner.last_stats,
            learned_min=float(np.min(callback.learned)),
            learned_max=float(np.max(callback.learned)),
            nonzero=float(np.mean(np.abs(callback.learned) > 1e-6)),
        )
    env.close()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="MetaWorldAssembly")
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--demos", type=int, default=5, help="expert demos (paper: 5)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--threads", type=int, default=1, help="torch CPU threads (SAC's nets are small)"
    )
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    task = get_spec(args.task).id
    demos = _demos(task, gym.make(task, obs_mode="state", cameras=()), args.demos)
    plain = run(task, args.steps, False, None, args.seed)
    dense = run(task, args.steps, True, demos, args.seed)
    per_k = 1000 / args.steps
    print(
        f"SAC on {task} (state obs), {args.steps} steps, {len(demos)} demos, seed {args.seed}, "
        f"{args.threads} torch thread(s)"
    )
    print(f"{'reward':<16}{'s / 1k steps':>13}{'ratio':>7}  episodes' max stage")
    for name, r in (("sparse stages", plain), ("learned dense", dense)):
        print(
            f"{name:<16}{r['seconds'] * per_k:13.1f}{r['seconds'] / plain['seconds']:7.2f}  "
            f"{r['max_stages']}"
        )
    print(
        f"learner: {dense['updates']} gradient steps, last {dense['stats']}; learned term in "
        f"[{dense['learned_min']:+.3f}, {dense['learned_max']:+.3f}], non-zero on "
        f"{dense['nonzero']:.0%} of steps"
    )


if __name__ == "__main__":
    main()
