"""Steps/s with image observations: our 11 MuJoCo tasks against the raw simulator envs.

For each Meta-World, robosuite and Gymnasium-Robotics task, one run measures three envs on
the same random actions:

- ``ours``: ``gym.make("StageGym/<Task>-v0")`` (fast render settings, default cameras).
- ``raw default``: the simulator's own env as its user gets it, with its own render settings,
  producing the same images per agent step: Meta-World ``gym.make("Meta-World/MT1", ...)``
  stepped twice (our action repeat) then ``render()`` of ``corner4`` at 224 px; robosuite
  ``robosuite.make`` with camera observations of ``agentview`` and ``robot0_eye_in_hand`` at
  128 px (its default hard reset included); Gymnasium-Robotics ``gym.make(<its id>,
  render_mode="rgb_array", width=128, height=128)`` stepped then ``render()`` of its own
  default view (gymnasium's ``MujocoRenderer``; Fetch's 50-step and FrankaKitchen's
  280-step time limits are within an episode of ``--steps`` steps).
- ``raw equal``: the same raw env with our render settings (MSAA off, shadow map and planar
  reflections off; robosuite with ``hard_reset=False`` so that they persist, as ours does).

Timing. Each task's three envs take turns at every agent step (the order rotating), on the
same random actions, each starting a new episode every ``--steps`` steps, for ``--blocks``
episodes (the slow raw default env ``--default-blocks`` episodes). Every step and reset is
timed in CPU seconds of this process (``time.process_time``: all its threads, so the OpenGL
rasteriser's worker threads count too); taking turns step by step, all three envs see the
same load from other processes on a shared machine. Rates come from medians:
``steps/s`` is per CPU-second over a whole episode of the task's horizon (100 agent steps),
``100 / (reset + 100 x step)`` with the median reset and the median step; ``step only``
leaves the reset out.

Ratios: ours / raw default (target >= 5x) and ours / raw equal (target >= 0.97x).
The breakdown (ms per agent step, medians) splits each env's step into the
simulator step (physics, controller, the simulator's own observation code) and rendering.

RobosuiteDoor sits at ~4.4-5.8x the raw default from run to run (the one row under 5x in
most runs). Its front camera sees the whole Panda and its pedestal, ~139k triangles, and the
wrist camera ~42k: on Mesa's llvmpipe a frame then costs what its vertices cost, whatever
its pixels (measured: the front camera 14.8 ms CPU at 16x16 px, 20.1 ms at 128 px, 24.7 ms
at 256 px; without the headlight, the lights or the skybox within 1-2 ms of that; the same
with ``LP_NUM_THREADS`` 1 or unset, EGL or OSMesa). Nothing left out of the frame would
keep it exact: the pedestal alone (33k triangles) changes ~2,600 front and ~600 wrist
pixels. Its remaining ~7 ms are robosuite's physics and OSC controller (25 substeps).

    python benchmarks/bench_mujoco.py [--steps 10] [--blocks 10] [--default-blocks 3]
                                      [--only MetaWorldAssembly,RobosuiteLift] [--detail 20]
"""

from __future__ import annotations

import argparse
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

import stagegym
from stagegym.envs import _mujoco
from stagegym.specs import TASKS, TaskSpec

TARGET_DEFAULT = 5.0
TARGET_EQUAL = 0.97
KINDS = ("ours", "raw default", "raw equal")


@dataclass
class Runner:
    """One env under test: ``reset()``, ``step(action)`` and the CPU seconds it spent
    rendering (``render_s``, accumulated by the runner)."""

    reset: Callable[[], Any]
    step: Callable[[np.ndarray], Any]
    close: Callable[[], Any]
    render_s: list[float] = field(default_factory=lambda: [0.0])
    env: Any = None  # the env under the runner (ours: the StageEnv)


def _timed(fn: Callable[..., Any], account: list[float]) -> Callable[..., Any]:
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        start = time.process_time()
        try:
            return fn(*args, **kwargs)
        finally:
            account[0] += time.process_time() - start

    return wrapper


def _fast_scene(scene: Any) -> None:
    import mujoco

    for flag in _mujoco.FAST_SCENE_FLAGS_OFF:
        scene.flags[getattr(mujoco.mjtRndFlag, flag)] = 0


def make_ours(spec: TaskSpec) -> Runner:
    env = gym.make(spec.id)
    base = env.unwrapped
    seeds = iter(range(1, 1 << 30))

    def reset() -> Any:
        # a new episode each time, as the raw envs' unseeded resets draw theirs: a frame's
        # cost depends a little on where the objects are
        return env.reset(seed=next(seeds))

    runner = Runner(reset=reset, step=env.step, close=env.close, env=base)
    base._sim_render_cameras = _timed(base._sim_render_cameras, runner.render_s)
    return runner


def make_raw_metaworld(spec: TaskSpec, fast: bool) -> Runner:
    env = gym.make(
        "Meta-World/MT1",
        env_name=spec.backend_id,
        render_mode="rgb_array",
        camera_name="corner4",
        width=spec.image_size,
        height=spec.image_size,
    )
    raw = env.unwrapped
    if fast:
        raw.model.vis.quality.offsamples = 0  # read when the render context is made
    env.reset(seed=0)
    env.render()
    if fast:
        _fast_scene(raw.mujoco_renderer._get_viewer("rgb_array").scn)
    return _viewer_runner(spec, env, raw.mujoco_renderer._get_viewer("rgb_array"))


def _viewer_runner(spec: TaskSpec, env: gym.Env, viewer: Any) -> Runner:
    """A raw env stepped ``action_repeat`` times per agent step, then ``render()``-ed."""
    runner = Runner(reset=None, step=None, close=env.close)  # type: ignore[arg-type]

    def render() -> None:
        # Gymnasium makes a viewer's GL context current only when that env has several
        # viewers; with three envs in this process, the others' contexts would be current.
        # A user with one env always has its own context current.
        viewer.make_context_current()
        env.render()

    render = _timed(render, runner.render_s)

    def step(action: np.ndarray) -> None:
        for _ in range(spec.action_repeat):
            env.step(action)
        render()

    def reset() -> None:
        env.reset()
        render()

    runner.reset, runner.step = reset, step
    return runner


def make_raw_robosuite(spec: TaskSpec, fast: bool) -> Runner:
    import robosuite
    from robosuite.controllers import load_composite_controller_config

    from stagegym.envs.robosuite import robosuite_kwargs

    kwargs = robosuite_kwargs(spec.backend_id)
    kwargs.update(horizon=spec.horizon * 10, ignore_done=False)  # robosuite's own defaults
    env = robosuite.make(
        **kwargs,
        controller_configs=load_composite_controller_config(robot="Panda"),
        has_renderer=False,
        has_offscreen_renderer=True,
        use_camera_obs=True,
        camera_names=["agentview", "robot0_eye_in_hand"],
        camera_heights=spec.image_size,
        camera_widths=spec.image_size,
        hard_reset=not fast,
    )
    if fast:
        env.sim.model._model.vis.quality.offsamples = 0
        env.sim._render_context_offscreen = None  # rebuilt at reset with offsamples 0
        env.reset()
        _fast_scene(env.sim._render_context_offscreen.scn)
    env.reset()
    runner = Runner(reset=env.reset, step=None, close=env.close, env=env)  # type: ignore[arg-type]

    # A hard reset builds a new MjSim: wrap each one's render (camera observables call it).
    def watch_sim() -> None:
        sim = env.sim
        if not getattr(sim, "_bench_timed", False):
            sim.render = _timed(sim.render, runner.render_s)
            sim._bench_timed = True

    # robosuite renders into whichever GL context is current; with three envs in this
    # process make this env's own current first, as it always is for a user with one env
    # (a hard reset makes its new context current when it builds it)
    def reset() -> None:
        env.sim._render_context_offscreen.gl_ctx.make_current()
        env.reset()
        watch_sim()

    def step(action: np.ndarray) -> None:
        env.sim._render_context_offscreen.gl_ctx.make_current()
        env.step(action.astype(np.float64))

    watch_sim()
    runner.reset, runner.step = reset, step
    return runner


def make_raw_robotics(spec: TaskSpec, fast: bool) -> Runner:
    """Gymnasium-Robotics' env from ``gym.make`` as its user gets it, ``render()`` of its own
    default view at our image size after every step (FrankaKitchen's renderer lives on its
    inner robot env)."""
    import contextlib
    import io

    with contextlib.redirect_stderr(io.StringIO()):  # its import-time notice
        import gymnasium_robotics

    gym.register_envs(gymnasium_robotics)
    size = spec.image_size
    env = gym.make(spec.backend_id, render_mode="rgb_array", width=size, height=size)
    raw = env.unwrapped
    holder = getattr(raw, "robot_env", raw)
    if fast:
        holder.model.vis.quality.offsamples = 0  # read when the render context is made
    env.reset(seed=0)
    env.render()
    viewer = holder.mujoco_renderer._get_viewer("rgb_array")
    if fast:
        _fast_scene(viewer.scn)
    return _viewer_runner(spec, env, viewer)


def _cpu(fn: Callable[[], Any]) -> float:
    start = time.process_time()
    fn()
    return time.process_time() - start


def bench_task(
    spec: TaskSpec, steps: int, blocks: int, default_blocks: int
) -> dict[str, dict[str, float]]:
    """Per kind: median reset and step CPU seconds, and the median render part of a step.

    The envs take turns at every agent step (the order rotating), so that all three see the
    same state of a shared machine; each starts a new episode every ``steps`` steps. The raw
    default env, several times slower and far from its target, takes part in the first
    ``default_blocks`` episodes only."""
    raw = {
        "metaworld": make_raw_metaworld,
        "robosuite": make_raw_robosuite,
        "robotics": make_raw_robotics,
    }[spec.backend]
    runners = {
        "ours": make_ours(spec),
        "raw default": raw(spec, fast=False),
        "raw equal": raw(spec, fast=True),
    }
    rng = np.random.default_rng(0)
    for runner in runners.values():  # warm-up: first frames, lazy imports, JIT
        runner.reset()
        runner.step(rng.uniform(-1, 1, spec.action_dim).astype(np.float32))
    samples: dict[str, dict[str, list[float]]] = {
        k: {"reset": [], "step": [], "render": []} for k in runners
    }
    for turn in range(blocks * steps):
        action = rng.uniform(-1, 1, spec.action_dim).astype(np.float32)
        block = turn // steps
        order = KINDS[turn % 3 :] + KINDS[: turn % 3]
        for kind in order:
            if kind == "raw default" and block >= default_blocks:
                continue
            runner, sample = runners[kind], samples[kind]
            if turn % steps == 0:
                sample["reset"].append(_cpu(runner.reset))
            runner.render_s[0] = 0.0
            sample["step"].append(_cpu(lambda r=runner, a=action: r.step(a)))
            sample["render"].append(runner.render_s[0])
    for runner in runners.values():
        runner.close()
    return {k: {name: float(np.median(v)) for name, v in s.items()} for k, s in samples.items()}


_PARTS = ("physics", "controller", "observables", "reward", "render", "other")


def detail_robosuite(spec: TaskSpec, steps: int) -> dict[str, dict[str, float]]:
    """ms of CPU per agent step in each part of a robosuite step, ours and raw default.

    A pass of its own, after the timed blocks (its instrumentation adds calls to every
    substep): ``physics`` = MuJoCo's ``mj_step1`` + ``mj_step2`` over the 25 substeps,
    ``controller`` = robosuite's ``_pre_action`` (OSC + gripper), ``observables`` = its
    observable sampling and dict (ours: the refresh after the step; raw: without the camera
    frames taken inside it), ``reward`` = ``_post_action``, ``render`` = the camera frames,
    ``other`` = the rest (ours: the step contract, stage flags, ``info``)."""
    out = {}
    for kind in ("ours", "raw default"):
        runner = make_ours(spec) if kind == "ours" else make_raw_robosuite(spec, fast=False)
        rng = np.random.default_rng(0)
        runner.reset()
        runner.step(rng.uniform(-1, 1, spec.action_dim).astype(np.float32))
        acc = {p: [0.0] for p in _PARTS}
        if kind == "ours":
            rs = runner.env.sim_env
            runner.env._observations = _timed(runner.env._observations, acc["observables"])
        else:
            rs = runner.env
            rs._update_observables = _timed(rs._update_observables, acc["observables"])
            rs._get_observations = _timed(rs._get_observations, acc["observables"])
        rs.sim.step1 = _timed(rs.sim.step1, acc["physics"])
        rs.sim.step2 = _timed(rs.sim.step2, acc["physics"])
        rs._pre_action = _timed(rs._pre_action, acc["controller"])
        rs._post_action = _timed(rs._post_action, acc["reward"])
        actions = rng.uniform(-1, 1, (steps, spec.action_dim)).astype(np.float32)
        runner.render_s[0] = 0.0
        start = time.process_time()
        for action in actions:
            runner.step(action)
        total = 1000 * (time.process_time() - start) / steps
        ms = {p: 1000 * v[0] / steps for p, v in acc.items()}
        ms["render"] = 1000 * runner.render_s[0] / steps
        if kind == "raw default":  # its camera frames are taken inside the observables
            ms["observables"] -= ms["render"]
        ms["other"] = total - sum(ms[p] for p in _PARTS if p != "other")
        ms["total"] = total
        out[kind] = ms
        runner.close()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10, help="agent steps per episode")
    parser.add_argument("--blocks", type=int, default=10, help="episodes per env")
    parser.add_argument(
        "--default-blocks", type=int, default=3, help="episodes of the raw default env"
    )
    parser.add_argument("--only", default="", help="comma-separated task names")
    parser.add_argument(
        "--detail",
        type=int,
        default=0,
        metavar="STEPS",
        help="also split robosuite steps into physics/controller/observables/render (ours "
        "vs raw default) over STEPS instrumented steps",
    )
    args = parser.parse_args()
    logging.getLogger("robosuite_logs").setLevel(logging.ERROR)
    gl = _mujoco.ensure_mujoco_gl()
    names = set(filter(None, args.only.split(",")))
    specs = [
        s
        for s in TASKS.values()
        if s.backend in ("metaworld", "robosuite", "robotics") and (not names or s.name in names)
    ]
    wall = time.perf_counter()
    results = {}
    for spec in specs:
        r = results[spec.name] = bench_task(spec, args.steps, args.blocks, args.default_blocks)
        horizon = spec.horizon
        episode = {k: horizon / (v["reset"] + horizon * v["step"]) for k, v in r.items()}
        r["episode"] = episode
        print(f"  {spec.name}: " + ", ".join(f"{k} {episode[k]:.1f}/s" for k in KINDS), flush=True)

    print(
        f"\nsteps per CPU-second with image observations, stagegym {stagegym.__version__}, "
        f"MUJOCO_GL={gl}; medians over {args.blocks} episodes ({args.default_blocks} for raw "
        f"default) of reset + {args.steps} steps per env, the envs taking turns at every step; "
        f"steps/s over an episode of 100 steps (reset included)"
    )
    header = (
        f"{'task':<24}{'ours':>7}{'raw def':>9}{'raw eq':>8}{'x default':>11}{'x equal':>9}"
        f"{'met':>5}   {'step only: x def':>16}{'x eq':>7}"
    )
    print(header)
    print("-" * len(header))
    all_met = True
    for spec in specs:
        r = results[spec.name]
        ep = r["episode"]
        x_def, x_eq = ep["ours"] / ep["raw default"], ep["ours"] / ep["raw equal"]
        s_def = r["raw default"]["step"] / r["ours"]["step"]
        s_eq = r["raw equal"]["step"] / r["ours"]["step"]
        met = x_def >= TARGET_DEFAULT and x_eq >= TARGET_EQUAL
        all_met &= met
        print(
            f"{spec.name:<24}{ep['ours']:>7.1f}{ep['raw default']:>9.2f}{ep['raw equal']:>8.1f}"
            f"{x_def:>10.2f}x{x_eq:>8.2f}x{'yes' if met else 'NO':>5}"
            f"   {s_def:>15.2f}x{s_eq:>6.2f}x"
        )
    print(
        f"\ntargets (x default >= {TARGET_DEFAULT}, x equal >= {TARGET_EQUAL}): "
        f"{'met on every row' if all_met else 'NOT met on every row'}"
    )

    print("\nbreakdown, ms per agent step (CPU): reset | step = simulator + render")
    print(f"{'task':<24}" + "".join(f"{k:>26}" for k in KINDS))
    for spec in specs:
        cells = []
        for kind in KINDS:
            v = results[spec.name][kind]
            ms = {k: 1000 * x for k, x in v.items()}
            cells.append(
                f"{ms['reset']:>7.0f} | {ms['step']:5.1f} = {ms['step'] - ms['render']:4.1f}+"
                f"{ms['render']:5.1f}"
            )
        print(f"{spec.name:<24}" + "".join(f"{c:>26}" for c in cells))
    rs_specs = [s for s in specs if s.backend == "robosuite"]
    if args.detail and rs_specs:
        print(
            f"\nrobosuite step in parts, ms CPU per agent step ({args.detail} instrumented steps)"
        )
        print(f"{'task':<24}{'env':<13}" + "".join(f"{p:>12}" for p in (*_PARTS, "total")))
        for spec in rs_specs:
            for kind, ms in detail_robosuite(spec, args.detail).items():
                print(
                    f"{spec.name:<24}{kind:<13}"
                    + "".join(f"{ms[p]:>12.1f}" for p in (*_PARTS, "total"))
                )
    print(f"\ntotal wall time {time.perf_counter() - wall:.0f} s")


if __name__ == "__main__":
    main()
