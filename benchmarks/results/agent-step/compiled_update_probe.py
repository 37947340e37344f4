"""How much ``torch.compile`` of DEMO3's whole update could give on the state-toy config:
``python compiled_update_probe.py MODE eager|whole`` (from the repository root, one torch
thread), the median CPU time of 50 updates after 10, eager or through ``torch.compile``
(dynamo splits the graph at the optimiser steps and the logged floats; the Q ensemble's
sparse dropout is drawn in the graph as a Bernoulli mask while compiling)."""

import importlib
import statistics
import sys
import time
from pathlib import Path

import torch

from demo3_agent import layers
from stagegym.devices import keep_freed_memory

_sparse_forward = layers.SparseDropout.forward


def _dropout_forward(self: layers.SparseDropout, x: torch.Tensor) -> torch.Tensor:
    if torch.compiler.is_compiling() and self.training and self.p > 0:
        return x * (torch.rand_like(x) >= self.p).to(x.dtype) * (1.0 / (1.0 - self.p))
    return _sparse_forward(self, x)


def main(mode: str, how: str) -> None:
    sys.path.insert(0, str(Path("benchmarks").resolve()))
    bench_agent = importlib.import_module("bench_agent")
    torch.set_num_threads(1)
    keep_freed_memory()
    layers.SparseDropout.forward = _dropout_forward
    bench = bench_agent.ModeBench(bench_agent.CONFIGS["state-toy"], mode, False, 500)
    update = bench.agent.update
    if how == "whole":
        update = torch.compile(update, dynamic=False)
    times = []
    for _ in range(60):
        batch, num_demo = bench_agent.sample_batch(bench.cfg, bench.replay, bench.demos)
        disc = None
        if bench.balanced:
            disc = bench_agent.sample_stage_states(
                [bench.demos, bench.replay], bench.cfg.disc_examples_per_class,
                bench_agent.NUM_STAGES, bench.disc_rng,
            )  # fmt: skip
        start = time.process_time()
        update(batch, num_demo=num_demo, disc_batch=disc)
        times.append((time.process_time() - start) * 1e3)
    print(mode, how, f"median update {statistics.median(times[10:]):.1f} ms (CPU time)")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
