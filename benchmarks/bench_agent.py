"""Compute per environment step of our DEMO3 agent in ``tdmpc2`` mode, against TD-MPC2.

One env step at update-to-data 1 costs one world-model + policy update (batch 256, horizon
3) and one MPPI planning step (512 samples, 6 iterations, 24 policy trajectories, 64
elites): TD-MPC2's defaults, which DEMO3 keeps. This script times both for our agent on
random data of the given shapes (no simulator: model compute only) and prints them beside
the public TD-MPC2 implementation's figures **as recorded on this machine type**
(``shared/PLATFORM.md``, Compute section: state observations, 2 threads, eager): the public
code is not a dependency of this project, so it is not re-run here. Target: ours at most
0.6x of those per env step.

    python benchmarks/bench_agent.py [--configs state-1M,state-5M,pixel-5M] [--threads 2]
                                     [--repeats 10] [--bf16]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

from demo3_agent.agent import Demo3Agent
from demo3_agent.buffer import EpisodeBuffer
from demo3_agent.config import Demo3Config

#: public TD-MPC2 on this CPU (PLATFORM.md), ms: (update, planning step); None = not recorded
PUBLIC_MS = {
    "state-1M": (125.0, 169.0),
    "state-5M": (420.0, 412.0),
    "pixel-5M": (910.0, None),
}
TARGET = 0.6
STATE_DIM, ACTION_DIM, EPISODE_LEN = 39, 4, 100  # a Meta-World-sized problem


def _shapes(config: str) -> dict[str, tuple[int, ...]]:
    if config.startswith("pixel"):
        return {"rgb_front": (64, 64, 3), "proprio": (4,)}
    return {"state": (STATE_DIM,)}


def _random_episodes(shapes: dict[str, tuple[int, ...]], n: int, seed: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    episodes = []
    for _ in range(n):
        obs = {
            k: rng.integers(0, 255, (EPISODE_LEN + 1, *s), dtype=np.uint8)
            if k.startswith("rgb_")
            else rng.normal(size=(EPISODE_LEN + 1, *s)).astype(np.float32)
            for k, s in shapes.items()
        }
        action = rng.uniform(-1, 1, (EPISODE_LEN, ACTION_DIM)).astype(np.float32)
        reward = rng.integers(0, 3, EPISODE_LEN).astype(np.float32)
        episodes.append({"obs": obs, "action": action, "reward": reward})
    return episodes


#: wall clock by default (the public figures are wall time on an idle machine); ``--cpu``
#: switches to this process's CPU time, steadier on a shared machine
_clock = time.perf_counter


def time_config(config: str, repeats: int, bf16: bool) -> tuple[float, float]:
    """Median ms of one update and of one planning step for ``config``."""
    size = config.split("-")[1]
    cfg = Demo3Config(
        task="StageGym/ToyPickPlace-v0",
        mode="tdmpc2",
        model_size=size,
        obs="rgb" if config.startswith("pixel") else "state",
        device="cpu",
        bf16=bf16,
    )
    shapes = _shapes(config)
    agent = Demo3Agent(cfg, shapes, ACTION_DIM, num_stages=2)
    buffer = EpisodeBuffer(10**6, seed=0, keys=list(shapes))
    buffer.extend(_random_episodes(shapes, 4, seed=0))
    obs = {k: v[0] for k, v in _random_episodes(shapes, 1, seed=1)[0]["obs"].items()}
    update_ms, plan_ms = [], []
    for i in range(repeats + 2):  # the first two warm the allocator up
        batch = buffer.sample(cfg.batch_size, cfg.horizon)
        start = _clock()
        agent.update(batch)
        mid = _clock()
        agent.act(obs, t0=i == 0)
        end = _clock()
        if i >= 2:
            update_ms.append((mid - start) * 1e3)
            plan_ms.append((end - mid) * 1e3)
    return statistics.median(update_ms), statistics.median(plan_ms)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", default="state-1M,state-5M,pixel-5M")
    parser.add_argument("--threads", type=int, default=2, help="torch threads (PLATFORM: 2)")
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--bf16", action="store_true", help="bfloat16 autocast (ours only)")
    parser.add_argument("--cpu", action="store_true", help="time in CPU seconds, not wall")
    args = parser.parse_args(argv)
    global _clock
    if args.cpu:
        _clock = time.process_time
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    print(
        f"DEMO3 agent, tdmpc2 mode, batch 256, horizon 3, MPPI 512 x 6, cpu, "
        f"{args.threads} threads, {'bf16' if args.bf16 else 'float32'}, "
        f"{'CPU' if args.cpu else 'wall'} time; medians of "
        f"{args.repeats}; public TD-MPC2 as recorded in PLATFORM.md (not re-run)"
    )
    header = (
        f"{'config':<10} {'update ms':>10} {'plan ms':>9} {'step ms':>9}"
        f" | {'public step':>11} {'ratio':>6}  target <= {TARGET}"
    )
    print(header)
    print("-" * len(header))
    for config in args.configs.split(","):
        update, plan = time_config(config, args.repeats, args.bf16)
        public_update, public_plan = PUBLIC_MS[config]
        ours = update + plan
        if public_plan is None:  # only the update was recorded: compare updates
            ratio, public, note = update / public_update, public_update, "(update only)"
        else:
            public = public_update + public_plan
            ratio, note = ours / public, ""
        met = "yes" if ratio <= TARGET else "NO"
        print(
            f"{config:<10} {update:>10.1f} {plan:>9.1f} {ours:>9.1f} | {public:>11.1f}"
            f" {ratio:>6.2f}  {met} {note}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
