"""Demo tooling benchmark on the built-in task: recording overhead, slice sampling, file sizes.

Usage::

    python benchmarks/bench_demos.py
    python benchmarks/bench_demos.py --episodes 20 --batch 256 --horizon 3

1. **Recording overhead.** Expert episodes on ``ToyPickPlace`` (64 px, two cameras), stepped
   through a bare env and through ``RecordDemos`` (observations + states, compressed writes).
   ``ratio`` = recorded steps/s / bare steps/s.
2. **Slice sampling.** ``DemoDataset.sample(batch, horizon)`` with images read lazily from
   the file (per-frame chunks) vs. ``in_memory=True``; ``ratio`` = lazy / in-memory time.
3. **File size** per episode: with images, state observations only, and compact (states only).
4. **Commit cost.** ``--commit-episodes`` random-action episodes recorded with images into a
   new file with ``commit_every=1`` (the default: each finished episode is moved into place,
   so a killed process loses none) and with ``commit_every=None`` (one commit at ``close``).
   Each commit copies the file so far into the next temporary file, so the cost per episode
   grows with the file: the table gives the mean per episode and the last episode's.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import gymnasium as gym

import stagegym  # noqa: F401 - registers the ids
from stagegym.demos import RecordDemos, load
from stagegym.experts import get_expert

TOY = "StageGym/ToyPickPlace-v0"


def _run(env: gym.Env, episodes: int) -> float:
    expert = get_expert(TOY)
    start = time.perf_counter()
    for seed in range(episodes):
        obs, _ = env.reset(seed=seed)
        expert.reset(env.unwrapped)
        done = False
        while not done:
            obs, _, terminated, truncated, _ = env.step(expert.act(env.unwrapped, obs))
            done = terminated or truncated
    return time.perf_counter() - start


def _commit_cost(folder: Path, episodes: int, commit_every: int | None) -> list[float]:
    """Seconds spent in each episode's final ``step`` (the write and, by default, the commit)
    beyond a normal step, and the ``close``."""
    env = RecordDemos(
        gym.make(TOY), folder / f"commit-{commit_every}.hdf5", commit_every=commit_every
    )
    env.action_space.seed(0)
    costs = []
    for seed in range(episodes):
        env.reset(seed=seed)
        for _ in range(99):
            env.step(env.action_space.sample())
        start = time.perf_counter()
        env.step(env.action_space.sample())  # the 100th step ends the episode
        costs.append(time.perf_counter() - start)
    start = time.perf_counter()
    env.close()
    costs[-1] += time.perf_counter() - start
    return costs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--horizon", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--commit-episodes", type=int, default=50)
    args = parser.parse_args()
    folder = Path(tempfile.mkdtemp(prefix="bench_demos_"))
    steps = args.episodes * 100

    bare = _run(gym.make(TOY), args.episodes)
    path = folder / "images.hdf5"
    env = RecordDemos(gym.make(TOY), path)
    recorded = _run(env, args.episodes)
    start = time.perf_counter()
    env.close()
    recorded += time.perf_counter() - start
    print("| recording | steps/s | ratio |\n|---|---|---|")
    print(f"| bare env | {steps / bare:.0f} | 1.00 |")
    print(f"| RecordDemos | {steps / recorded:.0f} | {bare / recorded:.2f} |")

    lazy, eager = load(path, seed=0), load(path, seed=0, in_memory=True)
    times = {}
    for name, ds in (("lazy (from file)", lazy), ("in memory", eager)):
        ds.sample(args.batch, args.horizon)  # warm the file cache and low-dim arrays
        start = time.perf_counter()
        for _ in range(args.repeats):
            ds.sample(args.batch, args.horizon)
        times[name] = (time.perf_counter() - start) / args.repeats
    print(f"\n| sample({args.batch}, {args.horizon}), 2 cameras 64 px | ms | ratio |")
    print("|---|---|---|")
    for name, seconds in times.items():
        print(f"| {name} | {1000 * seconds:.1f} | {seconds / times['in memory']:.2f} |")

    sizes = {"images + states": os.path.getsize(path) / args.episodes}
    for name, kwargs, compact in (
        ("state obs + states", {"obs_mode": "state", "cameras": ()}, False),
        ("compact (states only)", {"obs_mode": "state", "cameras": ()}, True),
    ):
        other = folder / f"{name.split()[0]}.hdf5"
        env = RecordDemos(gym.make(TOY, **kwargs), other, record_observations=not compact)
        _run(env, args.episodes)
        env.close()
        sizes[name] = os.path.getsize(other) / args.episodes
    print("\n| file | kB / episode | ratio |\n|---|---|---|")
    for name, size in sizes.items():
        print(f"| {name} | {size / 1e3:.1f} | {size / sizes['images + states']:.3f} |")

    n = args.commit_episodes
    print(f"\n| {n} episodes, images | episode end ms, mean | last episode ms | total s |")
    print("|---|---|---|---|")
    for label, every in (("commit_every=1 (default)", 1), ("commit_every=None", None)):
        costs = _commit_cost(folder, n, every)
        print(
            f"| {label} | {1000 * sum(costs) / n:.1f} | {1000 * costs[-1]:.1f} | {sum(costs):.2f} |"
        )
    size = os.path.getsize(folder / "commit-1.hdf5")
    print(f"(file of {n} episodes: {size / 1e6:.1f} MB)")


if __name__ == "__main__":
    main()
