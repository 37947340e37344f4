"""What the fused Mish kernels (``compile``) save per update and per planning step:
``python benchmarks/results/agent-step/fused_activations_probe.py CONFIG [REPEATS]`` (from the
repository root, one torch thread). For the tdmpc2 and demo3 modes of a ``bench_agent``
config it builds the agent twice with the same seed, the planner compiled in both, and
switches one copy's Mish activations back to the eager form; the four agents then update
and plan in turn, and the medians of their CPU times are printed."""

import importlib
import statistics
import sys
import time
from pathlib import Path

import torch

from demo3_agent.layers import fuse_activations, fused_compile_seconds
from stagegym.devices import keep_freed_memory


def main(config: str, repeats: int) -> None:
    sys.path.insert(0, str(Path("benchmarks").resolve()))
    bench_agent = importlib.import_module("bench_agent")
    torch.set_num_threads(1)
    keep_freed_memory()
    benches = {}
    for mode in ("tdmpc2", "demo3"):
        for fused in (False, True):
            bench = bench_agent.ModeBench(bench_agent.CONFIGS[config], mode, False, 500)
            assert bench.cfg.compile
            fuse_activations(bench.agent.model, fused=fused)
            benches[mode, fused] = bench

    bench_agent._clock = time.process_time  # CPU time, as `bench_agent --cpu`

    def step(bench) -> tuple[float, float]:
        """ms of the update alone (its sampling taken out) and of the planning step."""
        with_sampling, sampling, plan = bench.step()
        return with_sampling - sampling, plan

    for bench in benches.values():  # warm-up: compilation, allocator
        for _ in range(3):
            step(bench)
    print(f"{config}: fused kernels compiled in {fused_compile_seconds():.1f} s")
    times: dict = {key: [] for key in benches}
    for i in range(repeats):
        keys = list(benches)
        for key in keys[i % len(keys) :] + keys[: i % len(keys)]:
            times[key].append(step(benches[key]))
    print(f"{'config':10s} {'mode':7s} {'Mish':6s} {'update ms':>10s} {'plan ms':>8s}")
    for (mode, fused), rows in times.items():
        update = statistics.median(r[0] for r in rows)
        plan = statistics.median(r[1] for r in rows)
        kind = "fused" if fused else "eager"
        print(f"{config:10s} {mode:7s} {kind:6s} {update:10.1f} {plan:8.1f}")
    for mode in ("tdmpc2", "demo3"):
        ratios = [f[0] / e[0] for e, f in zip(times[mode, False], times[mode, True], strict=True)]
        print(
            f"{config} {mode}: fused / eager update, median of per-repeat ratios "
            f"{statistics.median(ratios):.3f}"
        )


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 20)
