"""What the learned stage reward costs: DiscriminatorRewardWrapper beside the raw env step.

For each task/observation setting it measures, with random actions:

- the raw env step (ms);
- the wrapped step with a trained learner but no update (scoring the new observation and
  storing it), as extra ms and as a ratio to the raw step;
- one gradient step (batch 256) and one default update (20 steps), plus its amortised cost
  per env step at the default ``update_every=100``, as a ratio to the raw step;
- one gradient step with torch's own thread setting instead of the learner's one thread.

Run: ``python benchmarks/bench_reward.py [--tasks ToyPickPlace MetaWorldAssembly ...]
[--steps 200] [--device auto]``. Timings vary with machine load: compare ratios from one run.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import gymnasium as gym
import torch

import stagegym  # noqa: F401  (registers the tasks)
from stagegym.specs import get_spec
from stagegym.wrappers import DiscriminatorRewardWrapper

DEFAULT = (
    "ToyPickPlace:state",
    "ToyPickPlace:rgb",
    "MetaWorldAssembly:state",
    "MetaWorldAssembly:rgb",
)


def _env(task: str, mode: str) -> gym.Env:
    kwargs: dict[str, Any] = {"obs_mode": "state", "cameras": ()} if mode == "state" else {}
    return gym.make(get_spec(task).id, **kwargs)


def _step_ms(env: gym.Env, steps: int, seed: int = 0) -> float:
    env.reset(seed=seed)
    env.action_space.seed(seed)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()
    return (time.perf_counter() - start) / steps * 1e3


def _grad_ms(wrapper: DiscriminatorRewardWrapper, steps: int, threads: int | None) -> float:
    learner = wrapper.learner
    learner.num_threads = threads
    learner.update(2)  # warm-up
    start = time.perf_counter()
    learner.update(steps)
    learner.num_threads = 1
    return (time.perf_counter() - start) / steps * 1e3


def bench(task: str, mode: str, steps: int, device: str) -> dict[str, float]:
    raw = _env(task, mode)
    _step_ms(raw, 5)
    raw_ms = _step_ms(raw, steps)
    raw.close()
    wrapper = DiscriminatorRewardWrapper(
        _env(task, mode), update_every=10**9, seed=0, device=device
    )
    _step_ms(wrapper, 110)  # one finished episode in the buffer
    wrapper.learner.update(1)  # trained: every step now runs the encoder + discriminator
    wrapped_ms = _step_ms(wrapper, steps, seed=1)
    grad_steps = wrapper.learner.gradient_steps
    grad_ms = _grad_ms(wrapper, max(10, grad_steps), threads=1)
    grad_default_ms = _grad_ms(wrapper, 10, threads=None)
    update_ms = grad_ms * grad_steps
    amortised = update_ms / 100  # default update_every
    wrapper.close()
    return {
        "raw_ms": raw_ms,
        "wrapped_ms": wrapped_ms,
        "step_overhead_ms": wrapped_ms - raw_ms,
        "step_ratio": wrapped_ms / raw_ms,
        "grad_ms": grad_ms,
        "grad_default_threads_ms": grad_default_ms,
        "update_ms": update_ms,
        "update_per_env_step_ratio": amortised / raw_ms,
        "total_ratio": (wrapped_ms + amortised) / raw_ms,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=list(DEFAULT), help="Task:state|rgb")
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--device", default="auto")
    args = parser.parse_args()
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} default threads, device "
        f"{args.device}; {args.steps} steps per setting"
    )
    header = (
        f"{'task':<26}{'raw ms':>8}{'wrapped':>9}{'+ms':>7}{'x raw':>7}"
        f"{'grad ms':>9}{'(torch thr)':>12}{'update ms':>11}{'upd/step':>9}{'total':>7}"
    )
    print(header)
    print("-" * len(header))
    for item in args.tasks:
        task, _, mode = item.partition(":")
        r = bench(task, mode or "state", args.steps, args.device)
        print(
            f"{task + ':' + (mode or 'state'):<26}{r['raw_ms']:8.2f}{r['wrapped_ms']:9.2f}"
            f"{r['step_overhead_ms']:7.2f}{r['step_ratio']:7.2f}{r['grad_ms']:9.2f}"
            f"{r['grad_default_threads_ms']:12.2f}{r['update_ms']:11.1f}"
            f"{r['update_per_env_step_ratio']:9.2f}{r['total_ratio']:7.2f}",
            flush=True,
        )
    print(
        "x raw: wrapped step / raw step (no update); upd/step: one default update (20 grad "
        "steps) every 100 env steps, per env step / raw step; total: both together."
    )


if __name__ == "__main__":
    main()
