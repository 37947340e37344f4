"""Steps/s with image observations: our 9 MuJoCo tasks against the raw simulator envs.

For each Meta-World and robosuite task, one run measures three envs on the same random
actions, each timed over ``reset() + --steps`` agent steps (the reset is part of an episode's
cost; robosuite's default hard reset rebuilds the model and its renderer):

- ``ours``: ``gym.make("StageGym/<Task>-v0")`` (fast render settings, default cameras).
- ``raw default``: the simulator's own env with its own render settings, producing the same
  images per agent step: Meta-World ``gym.make("Meta-World/MT1", ...)`` stepped twice (our
  action repeat) then ``render()`` of ``corner4`` at 224 px; robosuite ``robosuite.make`` with
  camera observations of ``agentview`` and ``robot0_eye_in_hand`` at 128 px.
- ``raw fast``: the same raw env with our settings applied (MSAA off, shadows and planar
  reflections off; robosuite with ``hard_reset=False`` so that they persist).

Ratios: ours / raw default (target >= 5x) and ours / raw fast (target >= 0.97x).

    python benchmarks/bench_mujoco.py [--steps 60] [--only MetaWorldAssembly,RobosuiteLift]
"""

from __future__ import annotations

import argparse
import logging
import time

import gymnasium as gym
import numpy as np

import stagegym
from stagegym.envs import _mujoco
from stagegym.specs import TASKS


def _time(reset, step, actions) -> float:
    start = time.perf_counter()
    reset()
    for action in actions:
        step(action)
    return len(actions) / (time.perf_counter() - start)


def _fast_scene(scene) -> None:
    import mujoco

    for flag in _mujoco.FAST_SCENE_FLAGS_OFF:
        scene.flags[getattr(mujoco.mjtRndFlag, flag)] = 0


def bench_ours(task_id: str, actions: np.ndarray) -> float:
    env = gym.make(task_id)
    env.reset(seed=0)
    env.step(actions[0])  # warm-up: first frame, lazy imports
    try:
        return _time(lambda: env.reset(seed=1), env.step, actions)
    finally:
        env.close()


def bench_raw_metaworld(spec, actions: np.ndarray, fast: bool) -> float:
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

    def step(action):
        for _ in range(spec.action_repeat):
            env.step(action)
        env.render()

    def reset():
        env.reset()
        env.render()

    try:
        return _time(reset, step, actions)
    finally:
        env.close()


def bench_raw_robosuite(spec, actions: np.ndarray, fast: bool) -> float:
    import robosuite
    from robosuite.controllers import load_composite_controller_config

    from stagegym.envs.robosuite import robosuite_kwargs

    kwargs = robosuite_kwargs(spec.backend_id)
    kwargs.update(horizon=len(actions) + 1, ignore_done=False)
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
    try:
        return _time(env.reset, env.step, actions.astype(np.float64))
    finally:
        env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=60, help="agent steps per measurement")
    parser.add_argument("--only", default="", help="comma-separated task names")
    args = parser.parse_args()
    logging.getLogger("robosuite_logs").setLevel(logging.ERROR)
    _mujoco.ensure_mujoco_gl()
    names = set(filter(None, args.only.split(",")))
    rows = []
    for spec in TASKS.values():
        if spec.backend not in ("metaworld", "robosuite") or (names and spec.name not in names):
            continue
        actions = np.random.default_rng(0).uniform(-1, 1, (args.steps, spec.action_dim))
        actions = actions.astype(np.float32)
        raw = bench_raw_metaworld if spec.backend == "metaworld" else bench_raw_robosuite
        ours = bench_ours(spec.id, actions)
        default = raw(spec, actions, fast=False)
        fast = raw(spec, actions, fast=True)
        rows.append((spec.name, ours, default, fast))
        print(f"  {spec.name}: ours {ours:.1f}, raw default {default:.1f}, raw fast {fast:.1f}")

    print(f"\nsteps/s with image observations (reset + {args.steps} steps), stagegym "
          f"{stagegym.__version__}, MUJOCO_GL={_mujoco.ensure_mujoco_gl()}")  # fmt: skip
    header = (
        f"{'task':<24}{'ours':>8}{'raw default':>13}{'raw fast':>10}{'x default':>11}{'x fast':>8}"
    )
    print(header)
    print("-" * len(header))
    for name, ours, default, fast in rows:
        print(
            f"{name:<24}{ours:>8.1f}{default:>13.1f}{fast:>10.1f}"
            f"{ours / default:>10.2f}x{ours / fast:>7.2f}x"
        )


if __name__ == "__main__":
    main()
