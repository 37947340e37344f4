"""Where a run's frozen BC policy falls short on ManiSkill PickPlace, episode by episode.

Loads a DEMO3 run folder (any phase after BC), rolls its BC policy out deterministically on
``--episodes`` seeded resets and prints, per episode, the highest stage reached, the step of
the first grasp, and the cube's closest and final distance to the goal (stage 2 needs
0.025 m). ``--noise S`` adds N(0, S) to every action, as phase 2's ``bc_noise`` does to
the BC policy's while seeding and annealing. Run from the repository root::

    python benchmarks/results/pickplace-issue12/probe_bc_maniskill/bc_rollouts.py RUN_DIR
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from demo3_agent.evaluate import load_run, read_run_config
from stagegym import training


def cube_goal_distance(env) -> float:
    task = env.unwrapped._ms.unwrapped
    return float(torch.linalg.norm(task.cube.pose.p - task.goal_site.pose.p))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=10_000, help="first reset seed")
    parser.add_argument("--noise", type=float, default=0.0, help="action noise std")
    args = parser.parse_args()
    cfg = read_run_config(args.run_dir)
    if cfg.task != "StageGym/PickPlace-v0":
        raise SystemExit(f"{args.run_dir}: a {cfg.task} run; this probe reads PickPlace's cube")
    env = training.make_env(cfg)
    _, agent, _, _ = load_run(args.run_dir, env=env)
    rng = np.random.default_rng(args.seed)
    grasped, closest = 0, []
    for episode in range(args.episodes):
        obs, _ = env.reset(seed=args.seed + episode)
        best, top_stage, grasp_step = float("inf"), 0, None
        for step in range(env.spec.max_episode_steps or 100):
            action = agent.act(obs, t0=step == 0, eval_mode=True, use_bc=True)
            if args.noise:
                noise = rng.normal(0.0, args.noise, action.shape)
                action = np.clip(action + noise, -1.0, 1.0).astype(np.float32)
            obs, stage, terminated, truncated, _ = env.step(action)
            distance = cube_goal_distance(env)
            best = min(best, distance)
            if stage >= 1 and grasp_step is None:
                grasp_step = step
            top_stage = max(top_stage, int(stage))
            if terminated or truncated:
                break
        grasped += grasp_step is not None
        closest.append(best)
        print(
            f"episode {episode}: max stage {top_stage}, first grasp at step {grasp_step}, "
            f"cube-goal closest {best:.3f} m, final {distance:.3f} m"
        )
    near = sum(d < 0.05 for d in closest)
    print(
        f"noise {args.noise}: grasped in {grasped}/{args.episodes}; "
        f"within 0.05 m of the goal in {near}"
    )
    env.close()


if __name__ == "__main__":
    main()
