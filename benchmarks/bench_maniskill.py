"""ManiSkill3 backend benchmark: wrapper overhead, render settings, expert success rates.

Usage::

    python benchmarks/bench_maniskill.py                 # overhead + render settings, all 7 ids
    python benchmarks/bench_maniskill.py --tasks PickPlace StackCube --steps 30
    python benchmarks/bench_maniskill.py --experts 50    # expert success over 50 seeds

1. **Wrapper overhead.** For each id, the StageGym env and the raw ManiSkill env with the same
   cameras and image size (``obs_mode="rgb"``, ``pd_ee_delta_pose`` / the G1's joint control,
   CPU sim) take the *same* random actions from the same seeded reset, so both follow the same
   trajectory (checked: the robots' joint positions must agree at the end). That matters: the
   render cost depends on what the cameras see (one PegInsertion random walk renders in
   160-250 ms a step), so two independent random walks differ by 10 % and more for no fault
   of either env. To compare equal simulator work, both run *one* control step per measured
   step: the StageGym env with its action repeat set to 1 for the measurement. ``ratio`` =
   StageGym steps/s / raw steps/s (target >= 0.97), with the lowest and highest ratio of the
   interleaved blocks. The raw env computes ManiSkill's default reward (normalized dense);
   ``--raw-reward sparse`` makes it skip that cost (the strictest baseline). The last columns
   show the agent step as shipped (action repeat 2, rendered once) against the raw env doing
   the same two control steps (rendering twice, as ManiSkill does on every ``step``).
2. **Render settings.** Time per camera capture for ManiSkill's shader packs ``minimal``
   (adopted) and ``default`` on the base camera of one task, and mean absolute pixel difference.
3. **Experts** (``--experts N``): success rate of each registered ManiSkill expert over N
   seeded episodes (seeds 0..N-1), with the first success step and seconds per episode.

Steps/s are per CPU-second of this process (``time.process_time``, all threads), and the two
envs of a row take turns on every step, so that load from other processes on a shared machine
affects the ratio little (it still moves the rates: lavapipe's CPU time per frame grows under
load). ``blocks`` is the range of the ratio over the 6 blocks of ``--steps / 6`` steps.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import gymnasium as gym
import numpy as np
import torch

import stagegym
from stagegym.envs.maniskill import CAMERA_UIDS
from stagegym.specs import TASKS

MANISKILL_IDS = [i for i, s in TASKS.items() if s.backend == "maniskill"]


def raw_env(task_id: str, shader: str = "minimal", reward_mode: str | None = None) -> Any:
    """The raw ManiSkill env with the cameras and image size of the StageGym task."""
    from mani_skill.utils.registration import REGISTERED_ENVS

    from stagegym.envs import maniskill as adapter

    spec = TASKS[task_id]
    cls = adapter.__dict__[spec.name]
    kwargs: dict[str, Any] = {
        "obs_mode": "rgb",
        "control_mode": cls.control_mode,
        "sim_backend": "physx_cpu",
        "render_backend": "cpu",
        "sensor_configs": {"width": spec.image_size, "height": spec.image_size},
    }
    kwargs["sensor_configs"]["shader_pack"] = shader
    if cls.robot_uids is not None:
        kwargs["robot_uids"] = cls.robot_uids
    if reward_mode is not None:
        kwargs["reward_mode"] = reward_mode
    return REGISTERED_ENVS[spec.backend_id].cls(**kwargs)


def _time_steps(step, n: int) -> float:
    # CPU time of this process (all its threads, lavapipe's included), not wall time: other
    # processes on a shared machine then do not skew the ratio
    start = time.process_time()
    for _ in range(n):
        step()
    return time.process_time() - start


def _time_pair(ours, theirs, actions: np.ndarray) -> tuple[float, float]:
    # the two envs take turns on every action (who goes first alternates), so a change in the
    # machine's load hits both alike
    t_ours = t_theirs = 0.0
    for i, action in enumerate(actions):
        for step in (ours, theirs) if i % 2 == 0 else (theirs, ours):
            start = time.process_time()
            step(action)
            seconds = time.process_time() - start
            if step is ours:
                t_ours += seconds
            else:
                t_theirs += seconds
    return t_ours, t_theirs


def bench_overhead(
    task_id: str, steps: int, blocks: int = 6, raw_reward: str | None = None
) -> dict[str, float]:
    env = gym.make(task_id).unwrapped
    env.reset(seed=0)
    raw = raw_env(task_id, reward_mode=raw_reward)
    raw.reset(seed=0)
    rng = np.random.default_rng(0)
    dim = env.action_space.shape[0]
    per = max(1, steps // blocks)

    def draw(n: int) -> np.ndarray:
        return rng.uniform(-1, 1, (n, dim)).astype(np.float32)

    def raw_twice(action: np.ndarray) -> None:
        raw.step(action)
        raw.step(action)

    env.action_repeat = 1
    _time_pair(env.step, raw.step, draw(1))  # warm-up
    ours, theirs, ours2, theirs2 = [], [], [], []
    for _ in range(blocks):
        # each env gets the same actions, so both render the same scenes
        env.action_repeat = 1
        t_ours, t_theirs = _time_pair(env.step, raw.step, draw(per))
        ours.append(t_ours)
        theirs.append(t_theirs)
        env.action_repeat = env.task.action_repeat
        t_ours, t_theirs = _time_pair(env.step, raw_twice, draw(per))
        ours2.append(t_ours)
        theirs2.append(t_theirs)
    qpos_ours = env.maniskill_env.agent.robot.get_qpos().cpu().numpy()
    qpos_raw = raw.agent.robot.get_qpos().cpu().numpy()
    n = per * blocks
    env.close()
    raw.close()
    block_ratios = np.array(theirs) / np.array(ours)
    return {
        "stagegym": n / sum(ours),
        "raw": n / sum(theirs),
        "ratio": sum(theirs) / sum(ours),
        "ratio_min": float(block_ratios.min()),
        "ratio_max": float(block_ratios.max()),
        "agent": n / sum(ours2),
        "raw_x2": n / sum(theirs2),
        "agent_ratio": sum(theirs2) / sum(ours2),
        "qpos_diff": float(np.abs(qpos_ours - qpos_raw).max()),
    }


def bench_render(task_id: str, shots: int) -> list[tuple[str, float, float]]:
    rows = []
    reference = None
    for shader in ("minimal", "default"):
        raw = raw_env(task_id, shader)
        raw.reset(seed=0)
        sensor = raw.scene.sensors[CAMERA_UIDS[TASKS[task_id].cameras[0]]]
        raw.scene.update_render(update_sensors=True, update_human_render_cameras=False)
        sensor.capture()
        sensor.get_obs(rgb=True, depth=False, position=False, segmentation=False)

        def shot(sensor=sensor) -> np.ndarray:
            sensor.capture()
            out = sensor.get_obs(rgb=True, depth=False, position=False, segmentation=False)
            return out["rgb"].cpu().numpy()

        seconds = _time_steps(shot, shots) / shots
        image = shot().astype(np.float64)
        reference = image if reference is None else reference
        rows.append((shader, seconds * 1000, float(np.abs(image - reference).mean())))
        raw.close()
    return rows


def bench_experts(task_ids: list[str], episodes: int) -> None:
    from stagegym.experts import get_expert

    print(f"\nExpert success over {episodes} seeded episodes (seeds 0..{episodes - 1})")
    print(f"{'task':<24}{'expert':<26}{'success':>9}{'mean first':>12}{'s/episode':>11}")
    for task_id in task_ids:
        try:
            expert = get_expert(task_id)
        except LookupError:
            print(f"{TASKS[task_id].name:<24}{'(none)':<26}")
            continue
        env = gym.make(task_id, **expert.env_kwargs)
        wins, firsts = 0, []
        start = time.perf_counter()
        for seed in range(episodes):
            obs, info = env.reset(seed=seed)
            expert.reset(env.unwrapped)
            first = None
            for t in range(TASKS[task_id].horizon):
                obs, _, _, _, info = env.step(expert.act(env.unwrapped, obs))
                if info["success"] and first is None:
                    first = t + 1
            wins += bool(info["success"])
            if first is not None:
                firsts.append(first)
        per = (time.perf_counter() - start) / episodes
        mean_first = float(np.mean(firsts)) if firsts else float("nan")
        print(
            f"{TASKS[task_id].name:<24}{expert.name:<26}{wins:>4}/{episodes:<4}"
            f"{mean_first:>12.1f}{per:>11.2f}",
            flush=True,
        )
        env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--tasks", nargs="*", help="task names (default: all 7)")
    parser.add_argument("--steps", type=int, default=30, help="measured steps per setting")
    parser.add_argument("--shots", type=int, default=20, help="captures per shader (0: skip)")
    parser.add_argument("--experts", type=int, default=0, help="expert episodes per task")
    parser.add_argument(
        "--raw-reward",
        choices=["normalized_dense", "sparse"],
        default=None,
        help="reward mode of the raw env (default: ManiSkill's own, normalized_dense)",
    )
    parser.add_argument("--threads", type=int, default=1, help="torch threads (both envs)")
    args = parser.parse_args()
    ids = [stagegym.get_spec(t).id for t in args.tasks] if args.tasks else MANISKILL_IDS
    # ManiSkill's CPU sim does many tiny torch ops; extra threads only add contention
    torch.set_num_threads(args.threads)

    if args.experts:
        bench_experts(ids, args.experts)
        return

    raw_reward = args.raw_reward or "normalized_dense"
    print(
        "Wrapper overhead (same random actions, 128 px, CPU sim + lavapipe; steps per "
        f"CPU-second; raw reward {raw_reward}, {torch.get_num_threads()} torch thread(s))"
    )
    print(
        f"{'task':<22}{'stagegym/s':>11}{'raw/s':>8}{'ratio':>7}{'blocks':>12}"
        f"{'agent/s':>9}{'raw x2/s':>10}{'ratio':>7}"
    )
    for task_id in ids:
        r = bench_overhead(task_id, args.steps, raw_reward=args.raw_reward)
        spread = f"{r['ratio_min']:.2f}-{r['ratio_max']:.2f}"
        print(
            f"{TASKS[task_id].name:<22}{r['stagegym']:>11.2f}{r['raw']:>8.2f}{r['ratio']:>7.2f}"
            f"{spread:>12}{r['agent']:>9.2f}{r['raw_x2']:>10.2f}{r['agent_ratio']:>7.2f}",
            flush=True,
        )
        if r["qpos_diff"] > 1e-4:
            print(f"  warning: trajectories diverged (max |qpos diff| {r['qpos_diff']:.2e})")

    if args.shots <= 0:
        return
    task = ids[0]
    print(f"\nRender settings ({TASKS[task].name}, {TASKS[task].cameras[0]} camera, 128 px)")
    print(f"{'shader':<10}{'ms/capture':>11}{'speed-up':>9}{'mean |diff| vs minimal':>24}")
    rows = bench_render(task, args.shots)
    slowest = max(ms for _, ms, _ in rows)
    for shader, ms, diff in rows:
        print(f"{shader:<10}{ms:>11.1f}{slowest / ms:>9.2f}{diff:>24.1f}")


if __name__ == "__main__":
    main()
