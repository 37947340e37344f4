"""Compute per environment step of our DEMO3 agent in each mode, optionally beside the public
TD-MPC2 re-run in the same benchmark run.

One env step at update-to-data 1 costs one update and one MPPI planning step. For each config
(``--configs``) and mode (``--modes``: ``tdmpc2``, ``modem``, ``demo3``) this script builds
the agent and its buffers the way ``demo3_agent.train`` does for that mode, on random data of
the config's shapes (no simulator: model compute only), and times per env step:

- **update**: ``trainer.sample_batch`` (replay only for ``tdmpc2``; half demos, half replay
  for ``modem``/``demo3``, with ``num_demo`` so that the policy prior's BC term runs), for
  ``demo3`` the class-balanced discriminator batch (``sample_stage_states``, batch/2 per
  class), then ``agent.update(batch, num_demo=..., disc_batch=...)``. The learned reward is
  live (the ``disc_gate`` already passed). An episode's end is included once per 100 steps
  (``replay.add`` of a finished episode; for ``demo3`` also the rebuild of the replay's stage
  index that the next balanced batch triggers). The replay holds ``--replay-episodes``
  episodes of 100 steps (500: the middle of a 100k-step run).
- **plan**: ``agent.act(obs)`` mid-episode (warm-started from the previous plan).

The process keeps the memory it frees for reuse, as the trainer does on CPU
(:func:`stagegym.devices.keep_freed_memory`; ``--system-malloc`` leaves glibc's default, under
which large image batches are mapped afresh every update).

The modes' timed steps are interleaved round-robin (the order rotates every repeat), so that
load on the machine hits all of them alike; ``--threads 1,2`` times every config at each thread
count in turn (rows ``state-5M/1t``, ``state-5M/2t``). After 2 untimed warm-up steps per mode, each
figure is the median of ``--repeats``.

With ``--reference DIR`` (a TD-MPC2 timing kit such as ``shared/anchors/tdmpc2``: see its
README), each config that the kit can reproduce (state-1M, state-5M, pixel-5M with one 3x64x64
image and no proprio) also runs the kit's ``time_official.py`` as a subprocess with the same
threads, batch size, horizon, MPPI samples and iterations, observation and action sizes and
repeats, between the two halves of our repeats (ours, public, ours), and its update (buffer
sampling included) and planning step (``act(t0=False)``) are printed beside ours. The kit
must be set up once (``bash DIR/setup.sh``, with ``KIT_HOME=...`` or ``--kit-home`` for a
writable place when DIR is read-only); ``--reference-setup`` runs it (with ``PYTHON`` = this
interpreter unless set, so that the kit's torch is ours). The public code times float32 wall
clock: ``--cpu`` is refused with ``--reference``, ``--bf16`` applies to ours only.
Without ``--reference`` the public figures recorded in ``shared/PLATFORM.md`` (2 threads, an
idle machine) are shown, labelled "recorded, not re-run" (ours/public against them only with
``--threads 2``).

Columns: ``update ms`` (sampling included), ``sample ms`` (the sampling part of it),
``plan ms``, ``step ms`` = update + plan, ``vs tdmpc2`` = the mode's step over the ``tdmpc2``
mode's step of the same repeat, minus 1 (median over repeats; the DEMO3 paper reports 7 % for
DEMO3, target here < 5 %), ``ours/public`` = step over the public TD-MPC2's step (target for
every mode: <= 0.5), ``h/100k`` = hours of compute per 100k env steps. Rows plan
as the trainer's ``cpu`` and ``paper`` presets do, compiled (``demo3:compile=false``: an eager
row), and update eagerly (``demo3:compile_update=true``: the update's losses compiled); a row
compiles in its first warm-up step, whose time is reported, not timed.

    OMP_NUM_THREADS=1 OMP_WAIT_POLICY=PASSIVE python benchmarks/bench_agent.py \\
        [--configs state-toy,pixel-toy,state-1M,state-5M,pixel-5M] [--modes tdmpc2,modem,demo3] \\
        [--threads 1,2] [--repeats 10] [--bf16] [--cpu] [--system-malloc] [--replay-episodes 500] \\
        [--reference shared/anchors/tdmpc2 [--kit-home DIR] [--reference-setup]]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shlex
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from demo3_agent.agent import Demo3Agent
from demo3_agent.buffer import EpisodeBuffer, sample_stage_states
from demo3_agent.config import Demo3Config
from demo3_agent.layers import fused_compile_seconds
from demo3_agent.trainer import sample_batch
from stagegym.core import is_image_key
from stagegym.dataclass_cli import parse_field_value
from stagegym.devices import keep_freed_memory

EPISODE_LEN, NUM_STAGES, NUM_DEMOS, WARMUP = 100, 2, 25, 2
TARGET_RATIO = 0.5  # ours (any mode) / public TD-MPC2 per env step
TARGET_OVERHEAD = 5.0  # DEMO3 over tdmpc2 per env step, % (the DEMO3 paper: 7 %)
MODES = ("tdmpc2", "modem", "demo3")


@dataclass(frozen=True)
class BenchConfig:
    """A model/problem size: Demo3Config overrides, observation shapes, action size, and the
    kit's ``time_official.py`` flags that select the same model (``None``: not reproducible)."""

    overrides: dict[str, Any]
    shapes: dict[str, tuple[int, ...]]
    action_dim: int
    reference: tuple[str, ...] | None
    note: str = ""


#: the CPU sweep's small model and planner (the ``cpu`` preset)
_TOY_AGENT: dict[str, Any] = {
    "model_size": "1M",
    "latent_dim": 128,
    "mlp_dim": 128,
    "enc_dim": 256,
    "num_samples": 128,
    "iterations": 3,
    "num_elites": 16,
    "num_pi_trajs": 8,
    "batch_size": 128,
}

CONFIGS: dict[str, BenchConfig] = {
    # the CPU sweep's small model and planner
    "state-toy": BenchConfig(
        {**_TOY_AGENT, "obs": "state"},
        {"state": (10,)},
        3,
        None,
        "the kit cannot set mlp_dim, num_elites or num_pi_trajs",
    ),
    # the same agent from the built-in task's two 64 px cameras and proprio (the pixel sweep)
    "pixel-toy": BenchConfig(
        {**_TOY_AGENT, "obs": "rgb"},
        {"rgb_top": (64, 64, 3), "rgb_hand": (64, 64, 3), "proprio": (5,)},
        3,
        None,
        "the kit cannot set mlp_dim, num_elites or num_pi_trajs",
    ),
    # Meta-World-sized problems at TD-MPC2's presets and defaults
    "state-1M": BenchConfig(
        {"model_size": "1M", "obs": "state"}, {"state": (39,)}, 4, ("--size", "1M")
    ),
    "state-5M": BenchConfig(
        {"model_size": "5M", "obs": "state"}, {"state": (39,)}, 4, ("--size", "5M")
    ),
    "pixel-5M": BenchConfig(
        {"model_size": "5M", "obs": "rgb"},
        {"rgb_front": (64, 64, 3), "proprio": (4,)},
        4,
        ("--size", "5M", "--obs", "rgb", "--rgb-channels", "3"),
        "public: one 3x64x64 image, no proprio",
    ),
}

#: public TD-MPC2 on this CPU (PLATFORM.md: 2 threads, idle machine), ms: (update, planning
#: step); None = not recorded. Recorded, not re-run: shown only without ``--reference``.
RECORDED_MS = {"state-1M": (125.0, 169.0), "state-5M": (420.0, 412.0), "pixel-5M": (910.0, None)}


#: wall clock by default (the public code is timed in wall time); ``--cpu`` switches to this
#: process's CPU time, steadier on a shared machine
_clock: Callable[[], float] = time.perf_counter


def parse_mode(text: str) -> tuple[str, dict[str, Any]]:
    """``MODE[:FIELD=VALUE[:FIELD=VALUE...]]``: an agent mode and ``Demo3Config`` fields to
    change for its row (``demo3:disc_per_class=16``), typed as the trainer's command line
    types them (:func:`stagegym.dataclass_cli.parse_field_value`).

    Example:
        >>> parse_mode("demo3:disc_per_class=16:bf16=true"), parse_mode("modem")
        (('demo3', {'disc_per_class': 16, 'bf16': True}), ('modem', {}))
    """
    mode, *pairs = text.split(":")
    fields = {f.name: f for f in dataclasses.fields(Demo3Config)}
    variant: dict[str, Any] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise ValueError(f"mode {text!r}: expected FIELD=VALUE after ':', got {pair!r}")
        if key not in fields:
            raise ValueError(f"unknown Demo3Config field(s) {[key]} in --modes")
        variant[key] = parse_field_value(fields[key], value)
    return mode, variant


# ---------------------------------------------------------------------- random data
def _obs_pool(shapes: dict[str, tuple[int, ...]], rng: np.random.Generator) -> list[dict]:
    """A few episodes' worth of random observations, shared by all episodes (saves memory)."""
    return [
        {
            k: rng.integers(0, 255, (EPISODE_LEN + 1, *s), dtype=np.uint8)
            if is_image_key(k)
            else rng.normal(size=(EPISODE_LEN + 1, *s)).astype(np.float32)
            for k, s in shapes.items()
        }
        for _ in range(4)
    ]


def _episode(pool: list[dict], action_dim: int, reached: int, rng: np.random.Generator) -> dict:
    """An episode whose stage reward rises to ``reached`` at random steps (never falls)."""
    rises = np.sort(rng.choice(np.arange(1, EPISODE_LEN), reached, replace=False))
    stage = np.searchsorted(rises, np.arange(EPISODE_LEN), side="right").astype(np.float32)
    return {
        "obs": pool[int(rng.integers(len(pool)))],
        "action": rng.uniform(-1, 1, (EPISODE_LEN, action_dim)).astype(np.float32),
        "reward": stage,
    }


class ModeBench:
    """One mode's agent, demo buffer and replay, built as ``demo3_agent.train`` builds them."""

    def __init__(
        self,
        config: BenchConfig,
        mode: str,
        bf16: bool,
        replay_episodes: int,
        seed: int = 0,
        variant: dict[str, Any] | None = None,
    ):
        variant = variant or {}
        cfg = Demo3Config(
            task="StageGym/ToyPickPlace-v0",
            mode=mode,
            device="cpu",
            bf16=bf16,
            seed=seed + 1,
            **{**config.overrides, **variant},
        )
        self.cfg = cfg
        # the row's name: the mode, and a variant's fields after it
        self.mode = ":".join([mode, *(f"{k}={v}" for k, v in variant.items())])
        rng = np.random.default_rng(seed)
        pool = _obs_pool(config.shapes, rng)
        self.agent = Demo3Agent(cfg, config.shapes, config.action_dim, NUM_STAGES)
        # steady state: the learned reward enters the targets (past the discriminator gate)
        self.agent.disc_updates = int(cfg.disc_gate or 0)
        keys = list(config.shapes)
        self.demos = EpisodeBuffer(10**9, seed=cfg.seed + 1, keys=keys)
        self.replay = EpisodeBuffer(10**9, seed=cfg.seed + 2, keys=keys)
        if cfg.pretrain or cfg.demo_oversampling or cfg.learned_reward:  # as the Trainer does
            demos = [_episode(pool, config.action_dim, NUM_STAGES, rng) for _ in range(NUM_DEMOS)]
            self.demos.extend(demos)
            if not cfg.demo_oversampling:
                self.replay.extend(demos)
        self._new_episode = lambda: _episode(
            pool, config.action_dim, int(rng.integers(NUM_STAGES + 1)), rng
        )
        self.replay.extend(self._new_episode() for _ in range(replay_episodes))
        self.replay.capacity = self.replay.num_steps  # FIFO from here: a steady size
        self.balanced = bool(cfg.learned_reward and cfg.disc_balanced)
        self.disc_rng = np.random.default_rng(cfg.seed + 4)
        self.obs = {k: v[0] for k, v in pool[0].items()}
        self.t0 = True
        self.params = sum(p.numel() for p in self.agent.model.parameters() if p.requires_grad)

    def step(self) -> tuple[float, float, float]:
        """One env step's compute: ms of (update incl. sampling, sampling, planning)."""
        cfg = self.cfg
        start = _clock()
        batch, num_demo = sample_batch(cfg, self.replay, self.demos)  # Trainer.update()
        disc_batch = None
        if self.balanced:
            buffers = [b for b in (self.demos, self.replay) if len(b)]
            disc_batch = sample_stage_states(
                buffers, cfg.disc_examples_per_class, NUM_STAGES, self.disc_rng
            )
        sampled = _clock()
        self.agent.update(batch, num_demo=num_demo, disc_batch=disc_batch)
        updated = _clock()
        self.agent.act(self.obs, t0=self.t0)
        planned = _clock()
        self.t0 = False
        # an episode ends every EPISODE_LEN steps: its replay.add, and the stage index rebuild
        # that it causes in the next balanced discriminator batch, amortised per step
        self.replay.add(self._new_episode())
        if self.balanced:
            self.replay._stage_examples()
        ended = _clock()
        episode_end = (ended - planned) / EPISODE_LEN
        return (
            (updated - start + episode_end) * 1e3,
            (sampled - start + episode_end) * 1e3,
            (planned - updated) * 1e3,
        )


def run_round_robin(benches: list[ModeBench], repeats: int, first: int, out: dict) -> None:
    """``repeats`` steps of every mode, interleaved; ``out[mode]`` gets one tuple a repeat."""
    for i in range(first, first + repeats):
        k = i % len(benches)
        for bench in benches[k:] + benches[:k]:
            out.setdefault(bench.mode, []).append(bench.step())


# ---------------------------------------------------------------------- the public kit
def kit_homes(kit: Path, kit_home: str | None) -> list[Path]:
    """Where the kit's setup.sh puts ``.venv/`` and ``build/`` (as its README says)."""
    if kit_home:
        return [Path(kit_home)]
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "tdmpc2-kit"
    return [kit, cache]


def find_kit_python(kit: Path, kit_home: str | None) -> Path | None:
    for home in kit_homes(kit, kit_home):
        python = home / ".venv" / "bin" / "python"
        if python.exists() and (home / "build" / "tdmpc2" / "tdmpc2.py").is_file():
            return python
    return None


def kit_env(kit_home: str | None, threads: int) -> dict[str, str]:
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), MKL_NUM_THREADS=str(threads))
    if kit_home:
        env["KIT_HOME"] = kit_home
    return env


def setup_command(kit: Path, kit_home: str | None) -> str:
    """The setup.sh call that ``--reference-setup`` makes (torch matched to ours)."""
    home = f"KIT_HOME={shlex.quote(kit_home)} " if kit_home else ""
    python = os.environ.get("PYTHON", sys.executable)
    return f"{home}PYTHON={shlex.quote(python)} bash {shlex.quote(str(kit / 'setup.sh'))}"


def run_reference(
    python: Path,
    kit: Path,
    kit_home: str | None,
    config: BenchConfig,
    cfg: Demo3Config,
    threads: int,
    repeats: int,
) -> dict[str, Any]:
    """The kit's ``time_official.py --json`` at our settings; raises RuntimeError on failure."""
    assert config.reference is not None
    cmd = [
        str(python),
        str(kit / "time_official.py"),
        *config.reference,
        "--threads",
        str(threads),
        "--batch-size",
        str(cfg.batch_size),
        "--horizon",
        str(cfg.horizon),
        "--num-samples",
        str(cfg.num_samples),
        "--iterations",
        str(cfg.iterations),
        "--action-dim",
        str(config.action_dim),
        "--repeats",
        str(repeats),
        "--warmup",
        str(WARMUP),
        "--json",
    ]
    if "state" in config.shapes:
        cmd += ["--obs-dim", str(config.shapes["state"][0])]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=kit_env(kit_home, threads))
    lines = proc.stdout.strip().splitlines()
    if proc.returncode != 0 or not lines:
        tail = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise RuntimeError(f"time_official.py exited {proc.returncode}: {tail}")
    report = json.loads(lines[-1])
    for key, ours in (("num_elites", cfg.num_elites), ("num_pi_trajs", cfg.num_pi_trajs)):
        if report.get(key, ours) != ours:
            raise RuntimeError(f"the kit ran {key}={report[key]}, ours is {ours}")
    return report


# ---------------------------------------------------------------------- one config
@dataclass
class Row:
    config: str
    mode: str
    update: float
    sample: float | None
    plan: float | None
    overhead: float | None = None  # % over the tdmpc2 mode, paired per repeat
    public_step: float | None = None  # for ours/public
    failed: bool = False  # a public run that failed (the mode says why)


def time_config(name: str, args: argparse.Namespace, python: Path | None) -> list[Row]:
    config = CONFIGS[name]
    benches = [
        ModeBench(config, mode, args.bf16, args.replay_episodes, variant=variant)
        for mode, variant in args.parsed_modes
    ]
    if args.bf16 and not benches[0].agent.autocast:
        print(f"{name}: bf16 autocast is off here (needs AMX or CUDA): float32", file=sys.stderr)
    run_round_robin(benches, WARMUP, 0, {})
    for bench in benches:
        if bench.agent.compile_seconds is not None:
            print(
                f"{name} {bench.mode}: its first planning step, compilation included, took "
                f"{bench.agent.compile_seconds:.1f} s",
                file=sys.stderr,
            )
        if bench.agent.update_compile_seconds is not None:
            print(
                f"{name} {bench.mode}: its first update, compilation included, took "
                f"{bench.agent.update_compile_seconds:.1f} s",
                file=sys.stderr,
            )
    if fused_compile_seconds():
        print(
            f"{name}: the fused Mish kernels took {fused_compile_seconds():.1f} s to compile "
            "(in this process so far)",
            file=sys.stderr,
        )
    samples: dict[str, list[tuple[float, float, float]]] = {}
    first_half = (args.repeats + 1) // 2
    run_round_robin(benches, first_half, WARMUP, samples)
    public: dict[str, Any] | str | None = None
    failed = False
    if python is not None and config.reference is not None:
        try:
            public = run_reference(
                python,
                args.reference,
                args.kit_home,
                config,
                benches[0].cfg,
                args.threads,
                args.repeats,
            )
        except (RuntimeError, OSError, ValueError) as err:
            public, failed = str(err), True
            print(f"{name}: public TD-MPC2 failed: {err}", file=sys.stderr)
    elif python is not None:
        public = f"not run: {config.note}"
    run_round_robin(benches, args.repeats - first_half, WARMUP + first_half, samples)

    rows = []
    base = samples.get("tdmpc2")
    for bench in benches:
        s = samples[bench.mode]
        update, sample, plan = (statistics.median(x) for x in zip(*s, strict=True))
        row = Row(name, bench.mode, update, sample, plan)
        if base is not None and bench.mode != "tdmpc2":
            row.overhead = 100 * statistics.median(
                (u + p) / (bu + bp) - 1 for (u, _, p), (bu, _, bp) in zip(s, base, strict=True)
            )
        rows.append(row)
    if isinstance(public, dict):
        pub = Row(
            name, "public TD-MPC2", public["update_ms"]["median"], None, public["act_ms"]["median"]
        )
        ours_params = benches[0].params
        print(
            f"{name}: public TD-MPC2 {public['params']:,} params (ours {ours_params:,}), "
            f"num_q {public.get('num_q')} (ours {benches[0].cfg.num_q}), torch "
            f"{public.get('torch')}, tensordict {public.get('tensordict')}, torchrl "
            f"{public.get('torchrl')}; load {public.get('loadavg_start')} -> "
            f"{public.get('loadavg_end')}" + (f"; {config.note}" if config.note else ""),
            file=sys.stderr,
        )
    elif public is None and name in RECORDED_MS:  # no --reference: the recorded figures
        rec_update, rec_plan = RECORDED_MS[name]
        pub = Row(name, "recorded*", rec_update, None, rec_plan)
    else:
        pub = None
        if isinstance(public, str):
            rows.append(
                Row(name, f"public TD-MPC2 {public}", float("nan"), None, None, failed=failed)
            )
    if pub is not None and pub.plan is not None and (pub.mode != "recorded*" or args.threads == 2):
        for row in rows:
            row.public_step = pub.update + pub.plan
    if pub is not None:
        rows.append(pub)
    return rows


def _fmt(x: float | None, spec: str, width: int) -> str:
    return f"{'-':>{width}}" if x is None else f"{x:>{width}{spec}}"


def format_row(row: Row) -> str:
    if row.update != row.update:  # NaN: a failed or skipped public run
        return f"{row.config:<11} {row.mode}"
    step = None if row.plan is None else row.update + row.plan
    overhead = None if row.overhead is None else f"{row.overhead:+.1f} %"
    ratio = None if row.public_step is None or step is None else step / row.public_step
    hours = None if step is None else step * 100_000 / 3_600_000
    return (
        f"{row.config:<11} {row.mode:<24} {row.update:>9.1f} {_fmt(row.sample, '.1f', 9)}"
        f" {_fmt(row.plan, '.1f', 8)} {_fmt(step, '.1f', 8)} {overhead or '-':>9}"
        f" {_fmt(ratio, '.2f', 11)} {_fmt(hours, '.2f', 7)}"
    )


HEADER = (
    f"{'config':<11} {'mode':<24} {'update ms':>9} {'sample ms':>9} {'plan ms':>8}"
    f" {'step ms':>8} {'vs tdmpc2':>9} {'ours/public':>11} {'h/100k':>7}"
)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--configs",
        default="state-1M,state-5M,pixel-5M",
        help=f"comma-separated, of {', '.join(CONFIGS)}",
    )
    parser.add_argument(
        "--modes",
        default=",".join(MODES),
        help="comma-separated agent modes, each MODE[:FIELD=VALUE...] (e.g. "
        "demo3:disc_per_class=16: a row of that mode with those Demo3Config fields)",
    )
    parser.add_argument(
        "--threads",
        default="2",
        help="torch threads, or several in turn (1,2: every config at each; PLATFORM: 2)",
    )
    parser.add_argument("--repeats", type=int, default=10, help="timed steps per mode")
    parser.add_argument("--bf16", action="store_true", help="bfloat16 autocast (ours only)")
    parser.add_argument("--cpu", action="store_true", help="time in CPU seconds, not wall")
    parser.add_argument(
        "--system-malloc",
        action="store_true",
        help="leave the C heap as glibc sets it (a trainer with keep_freed_memory=false)",
    )
    parser.add_argument(
        "--replay-episodes",
        type=int,
        default=500,
        help="100-step episodes in each replay (500: mid-way through 100k steps)",
    )
    parser.add_argument(
        "--reference",
        type=Path,
        metavar="DIR",
        help="a TD-MPC2 timing kit (time_official.py + setup.sh) to re-run",
    )
    parser.add_argument(
        "--kit-home",
        default=os.environ.get("KIT_HOME") or None,
        help="the kit's KIT_HOME: where its setup put .venv/ and build/",
    )
    parser.add_argument(
        "--reference-setup",
        action="store_true",
        help="run the kit's setup.sh first (idempotent; pip installs)",
    )
    args = parser.parse_args(argv)
    configs, args.modes = args.configs.split(","), args.modes.split(",")
    if unknown := [c for c in configs if c not in CONFIGS]:
        parser.error(f"unknown config(s) {unknown}: known {list(CONFIGS)}")
    try:
        args.parsed_modes = [parse_mode(m) for m in args.modes]
    except (ValueError, argparse.ArgumentTypeError) as err:
        parser.error(str(err))
    if unknown := [m for m, _ in args.parsed_modes if m not in MODES]:
        parser.error(f"unknown mode(s) {unknown}: known {list(MODES)}")
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    try:
        thread_counts = [int(t) for t in str(args.threads).split(",")]
    except ValueError:
        parser.error(f"--threads: comma-separated integers expected, got {args.threads!r}")
    if any(t < 1 for t in thread_counts):
        parser.error(f"--threads must be >= 1, got {args.threads}")
    args.threads = thread_counts[0]
    if args.reference is not None and args.cpu:
        parser.error("--cpu cannot be used with --reference: the public kit times wall clock")
    global _clock
    if args.cpu:
        _clock = time.process_time

    python = None
    if args.reference is not None:
        kit = args.reference = args.reference.resolve()
        if not (kit / "time_official.py").is_file() or not (kit / "setup.sh").is_file():
            parser.error(f"{kit} is not a TD-MPC2 timing kit (no time_official.py + setup.sh)")
        command = setup_command(kit, args.kit_home)
        if args.reference_setup:
            print(f"running {command}", file=sys.stderr)
            env = kit_env(args.kit_home, args.threads)
            env.setdefault("PYTHON", sys.executable)  # the kit's torch = ours
            rc = subprocess.run(
                ["bash", str(kit / "setup.sh")], env=env, stdout=sys.stderr
            ).returncode
            if rc != 0:
                print(f"error: {kit / 'setup.sh'} exited {rc}", file=sys.stderr)
                return 2
        python = find_kit_python(kit, args.kit_home)
        if python is None:
            where = " or ".join(str(h) for h in kit_homes(kit, args.kit_home))
            print(
                f"error: the TD-MPC2 kit {kit} is not set up (no .venv/ and build/ in {where}): "
                f"run `{command}` (a few minutes, pip installs from PyPI), or pass "
                "--reference-setup",
                file=sys.stderr,
            )
            return 2

    torch.manual_seed(0)
    kept = not args.system_malloc and keep_freed_memory()  # as the trainer does on CPU
    omp = " ".join(
        f"{k}={os.environ[k]}" for k in ("OMP_NUM_THREADS", "OMP_WAIT_POLICY") if k in os.environ
    )
    print(
        f"DEMO3 agent per env step (1 update + 1 MPPI step), modes {','.join(args.modes)}: cpu, "
        f"torch {torch.__version__}, {','.join(map(str, thread_counts))} torch thread(s) {omp}, "
        f"{'bf16 autocast' if args.bf16 else 'float32'} (ours), {'CPU' if args.cpu else 'wall'} "
        f"time, medians of {args.repeats} interleaved repeats, replay {args.replay_episodes} "
        f"episodes, {'freed memory kept' if kept else 'system malloc'}, load "
        f"{os.getloadavg()[0]:.2f}"
    )
    if python is not None:
        print(f"public TD-MPC2 re-run from {args.reference} between our two halves of repeats")
    else:
        print("* public TD-MPC2 as recorded in PLATFORM.md (2 threads, idle): recorded, not re-run")
    print(HEADER)
    print("-" * len(HEADER))
    rows = []
    for threads in thread_counts:
        args.threads = threads
        torch.set_num_threads(threads)
        for name in configs:
            for row in time_config(name, args, python):
                if len(thread_counts) > 1:  # one row per config and thread count
                    row.config = f"{name}/{threads}t"
                print(format_row(row), flush=True)
                rows.append(row)
    print(f"load at the end {os.getloadavg()[0]:.2f}")
    for row in rows:
        if row.mode.split(":")[0] == "demo3" and row.overhead is not None:
            met = "yes" if row.overhead < TARGET_OVERHEAD else "NO"
            label = "DEMO3" + row.mode[len("demo3") :]
            print(
                f"{row.config}: {label} over tdmpc2 {row.overhead:+.1f} % per env step "
                f"(the paper: 7 %; target < {TARGET_OVERHEAD:.0f} %: {met})"
            )
        if row.mode == "demo3" and row.plan:
            # MoDem is DEMO3 without the learned reward: same schedule, same planner
            modem = next((r for r in rows if r.config == row.config and r.mode == "modem"), None)
            if modem is not None and modem.plan:
                share = (row.update + row.plan) / (modem.update + modem.plan) - 1
                print(
                    f"{row.config}: DEMO3 over modem {100 * share:+.1f} % per env step, "
                    "from the medians (the learned reward's own cost: discriminators, their "
                    "balanced batches, the dense targets)"
                )
        if row.public_step is not None and row.plan is not None:
            ratio = (row.update + row.plan) / row.public_step
            met = "yes" if ratio <= TARGET_RATIO else "NO"
            print(
                f"{row.config}: ours ({row.mode} mode) / public TD-MPC2 {ratio:.2f} per env "
                f"step (target <= {TARGET_RATIO}: {met})"
            )
    return 1 if any(r.failed for r in rows) else 0


if __name__ == "__main__":
    raise SystemExit(main())
