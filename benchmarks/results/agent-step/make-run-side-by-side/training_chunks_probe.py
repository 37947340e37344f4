"""How long `make run`'s training steps take after each kind of evaluation, or at each
torch thread count, in one process.

`make run`'s agent (the `cpu` preset on ToyPickPlace, 300 BC steps, 1,000 seeding steps,
two torch threads), then one chunk of 300 training steps (one planned action and one update
each) per letter of ORDER: ``S`` / ``O`` run a 10-episode evaluation side by side / one
episode at a time before the chunk, a digit sets the torch thread count for it, ``P`` trains
the chunk at one torch thread with each step's planning on the main thread beside the
previous step's update on a second one (a timing only: the planner reads the parameters
while the update writes them). From a checkout whose demos `make run` made:

    python training_chunks_probe.py SOOSSOOSSOOS   # after-evaluations.txt
    python training_chunks_probe.py 1221122112     # threads.txt
    python training_chunks_probe.py 2PP22PP2       # overlap.txt
"""

from __future__ import annotations

import sys
import tempfile
import time
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

import torch

from demo3_agent.config import Demo3Config
from demo3_agent.trainer import Trainer, evaluate


def main(order: str) -> None:
    cfg = Demo3Config(
        task="ToyPickPlace",
        demos="runs/quickstart/demos/ToyPickPlace.hdf5",
        preset="cpu",
        threads=2,
        steps=6000,
        bc_steps=300,
        eval_episodes=10,
        run_dir=tempfile.mkdtemp(),
    )
    trainer = Trainer(cfg, Path(cfg.run_dir) / "probe", progress=False)
    trainer.pretrain_bc()
    while trainer.state["step"] < 1000:  # the seeding episodes, learning after each step
        trainer.collect_episode()
    env, agent = trainer.env, trainer.agent
    obs, _ = env.reset(seed=1)
    t = 0

    def planned_action() -> tuple[Any, float]:
        start = time.perf_counter()
        return agent.act(obs, t0=t == 0), time.perf_counter() - start

    def env_step(action: Any) -> None:
        nonlocal obs, t
        obs, _, terminated, truncated, _ = env.step(action)
        t += 1
        if terminated or truncated:
            obs, _ = env.reset(seed=t)
            t = 0

    def train_chunk(steps: int = 300) -> tuple[float, float, float, float]:
        wall, cpu = time.perf_counter(), time.process_time()
        acting = updating = 0.0
        for _ in range(steps):
            action, seconds = planned_action()
            acting += seconds
            env_step(action)
            start = time.perf_counter()
            trainer.update()
            updating += time.perf_counter() - start
        return time.perf_counter() - wall, time.process_time() - cpu, acting, updating

    def overlapped_chunk(steps: int = 300) -> tuple[float, float, float, float]:
        torch.set_num_threads(1)
        wall, cpu = time.perf_counter(), time.process_time()
        acting = waiting = 0.0
        pending: Future | None = None
        with ThreadPoolExecutor(1) as pool:
            for _ in range(steps):
                action, seconds = planned_action()
                acting += seconds
                start = time.perf_counter()
                if pending is not None:
                    pending.result()
                waiting += time.perf_counter() - start
                env_step(action)
                pending = pool.submit(trainer.update)
            assert pending is not None
            pending.result()
        return time.perf_counter() - wall, time.process_time() - cpu, acting, waiting

    print("warm", train_chunk(100), flush=True)
    for letter in order:
        if letter == "P":
            wall, cpu, acting, waiting = overlapped_chunk()
            print(
                f"P overlapped | chunk wall {wall:6.1f} cpu {cpu:6.1f} "
                f"act {acting:5.1f} wait for update {waiting:5.1f}",
                flush=True,
            )
            continue
        if letter.isdigit():
            torch.set_num_threads(int(letter))
            label = f"{letter} thread(s)"
        else:
            envs = trainer.eval_envs if letter == "S" else trainer.eval_envs[:1]
            start = time.perf_counter()
            evaluate(agent, envs, 10, 123)
            label = f"{letter} eval {time.perf_counter() - start:5.1f}s"
        wall, cpu, acting, updating = train_chunk()
        print(
            f"{label} | chunk wall {wall:6.1f} cpu {cpu:6.1f} "
            f"act {acting:5.1f} update {updating:5.1f}",
            flush=True,
        )


if __name__ == "__main__":
    main(sys.argv[1])
