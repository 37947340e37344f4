"""Evaluate a trained DEMO3 run: ``demo3-eval RUN_DIR_OR_CHECKPOINT`` (or ``python -m
demo3_agent.evaluate``).

The run's ``config.json`` rebuilds the agent and the env as the run made them
(:func:`stagegym.training.make_env`); the checkpoint (``<run>/checkpoint.pt``, or the file
given, e.g. ``checkpoint.prev.pt``) fills the agent. Seeded evaluation episodes of the
planner or the policy prior follow, by default the run's own evaluation episodes (its
:func:`~stagegym.training.eval_seed`, so the numbers compare with its ``eval.csv``); the
success rate and mean max stage are printed and, with ``--video``, the first episode is
written as an mp4 (a run on state observations renders the task's cameras for it, which the
agent does not see). A missing or unreadable run folder, config or checkpoint is one line
(``demo3-eval: error: ...``, exit status 1), not a traceback.

Example (after a run of ``demo3-train --preset smoke --task ToyPickPlace --run-dir runs``):

.. code-block:: text

    $ demo3-eval runs/ToyPickPlace-demo3-s1 --episodes 5 --video eval.mp4
    StageGym/ToyPickPlace-v0 demo3 seed 1, planner at step 300: success rate 0.20 over 5
    episodes (seeds 1001000-1001004), max stage 0.80 of 2, return 41.2
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch

import stagegym
from demo3_agent.agent import Demo3Agent
from demo3_agent.config import Demo3Config
from demo3_agent.trainer import agent_obs_shapes, evaluate, load_checkpoint
from stagegym import training
from stagegym.checkpoints import previous_path, read_json, reading
from stagegym.dataclass_cli import training_errors
from stagegym.errors import CheckpointError

__all__ = [
    "POLICIES",
    "PlannerPolicy",
    "build_parser",
    "evaluate_run",
    "load_run",
    "main",
    "read_run_config",
]

#: what acts in the episodes: MPPI over the world model, or the policy prior alone
POLICIES = ("planner", "prior")


class PlannerPolicy:
    """An agent's planner as a :class:`~stagegym.episodes.EnvPolicy` (evaluation mode,
    warm-started from its last plan within an episode), for
    :func:`stagegym.episodes.run_episode` and
    :func:`stagegym.reward.quality.policy_rollouts`."""

    def __init__(self, agent: Demo3Agent) -> None:
        self.agent, self.first = agent, True

    def reset(self, env: Any) -> None:
        self.first = True

    def act(self, env: Any, obs: dict[str, Any]) -> Any:
        action = self.agent.act(obs, t0=self.first, eval_mode=True)
        self.first = False
        return action


def _locate(path: str | Path) -> tuple[Path, Path]:
    """The run folder and the checkpoint file of a run folder or checkpoint ``path``."""
    path = Path(path)
    if path.is_dir():
        return path, path / "checkpoint.pt"
    if path.is_file():
        return path.parent, path
    raise CheckpointError(f"{path}: no such run folder or checkpoint file")


def read_run_config(path: str | Path) -> Demo3Config:
    """The :class:`Demo3Config` of the run folder or checkpoint ``path`` (its folder's
    ``config.json``); a problem is a :class:`~stagegym.checkpoints.CheckpointError`."""
    config_file = _locate(path)[0] / "config.json"
    with reading(config_file, "run config (config.json, written by demo3_agent.train)"):
        return Demo3Config.from_dict(read_json(config_file))


def load_run(
    path: str | Path, *, device: str | None = None, env: gym.Env | None = None
) -> tuple[Demo3Config, Demo3Agent, dict[str, Any], Path]:
    """The config, the agent (on ``device``; ``None``: the run's) and the loop state of the
    DEMO3 run folder or checkpoint file ``path``, and the checkpoint file read. Any problem
    is a :class:`~stagegym.checkpoints.CheckpointError` naming the file.

    ``env``: an env of the run's task to read the observation shapes from (the agent keeps
    the keys of the run's ``obs`` mode, so an env with extra cameras will do); ``None``: one
    is made from the config and closed."""
    checkpoint = _locate(path)[1]
    cfg = read_run_config(path)
    if device is not None:
        cfg.device = device
    shapes_env = training.make_env(cfg) if env is None else env
    try:
        num_stages = shapes_env.unwrapped.num_stages  # the task's, or at cfg.stages
        agent = Demo3Agent(cfg, agent_obs_shapes(shapes_env, cfg),
                           shapes_env.action_space.shape[0], num_stages)  # fmt: skip
    finally:
        if env is None:
            shapes_env.close()
    if not checkpoint.exists() and previous_path(checkpoint).exists():
        raise CheckpointError(
            f"{checkpoint}: checkpoint missing; pass {previous_path(checkpoint)} to evaluate "
            "the one before it"
        )
    state = load_checkpoint(agent, checkpoint)
    return cfg, agent, state, checkpoint


def evaluate_run(
    path: str | Path,
    *,
    episodes: int | None = None,
    seed: int | None = None,
    policy: str = "planner",
    video: str | Path | None = None,
    device: str | None = None,
    side_by_side: int | None = None,
) -> dict[str, Any]:
    """Evaluate the run or checkpoint at ``path`` (see :func:`load_run`): ``episodes``
    episodes (``None``: the run's ``eval_episodes``) seeded ``seed, seed + 1, ...``
    (``None``: the run's evaluation seed) of ``policy`` (``planner`` or ``prior``), the
    first written to ``video`` if given, ``side_by_side`` of them at once (``None``: as
    the run evaluated, its ``eval_side_by_side``).

    Returns :func:`stagegym.evaluation.evaluate_policy`'s result (``success_rate``,
    ``max_stage``, ``return``, ``successes``) with ``task``, ``mode``, ``run_seed``,
    ``step`` (the checkpoint's), ``policy``, ``seed``, ``episodes``, ``num_stages``,
    ``checkpoint`` and ``video`` (the path written, or ``None``)."""
    if policy not in POLICIES:
        raise ValueError(f"policy must be one of {POLICIES}, got {policy!r}")
    cfg = read_run_config(path)
    spec = stagegym.get_spec(cfg.task)
    # one env for the agent's shapes and the episodes; a state run's has no cameras, so
    # for a video it renders them beside the agent's keys
    cameras = {"obs_mode": "rgb+state", "cameras": spec.cameras}
    env_kwargs = cameras if video is not None and cfg.obs == "state" else {}
    envs = [training.make_env(cfg, **env_kwargs)]
    try:
        cfg, agent, state, checkpoint = load_run(path, device=device, env=envs[0])
        if cfg.threads:
            torch.set_num_threads(cfg.threads)
        episodes = cfg.eval_episodes if episodes is None else int(episodes)
        seed = training.eval_seed(cfg) if seed is None else int(seed)
        width = cfg.eval_side_by_side if side_by_side is None else int(side_by_side)
        envs += [training.make_env(cfg, **env_kwargs) for _ in range(min(width, episodes) - 1)]
        result = evaluate(agent, envs, episodes, seed, plan=policy == "planner",
                          video_path=None if video is None else Path(video))  # fmt: skip
    finally:
        for env in envs:
            env.close()
    written = video is not None and Path(video).exists()
    return {
        **result,
        "task": spec.id,
        "mode": cfg.mode,
        "run_seed": cfg.seed,
        "step": int(state["step"]),
        "policy": policy,
        "seed": seed,
        "episodes": episodes,
        "num_stages": agent.num_stages,
        "checkpoint": str(checkpoint),
        "video": str(video) if written else None,
    }


def build_parser() -> argparse.ArgumentParser:
    """The command line: the run or checkpoint, ``--episodes``, ``--seed``, ``--video``,
    ``--policy``, ``--side-by-side`` and ``--device``."""
    parser = argparse.ArgumentParser(
        prog="demo3-eval",
        description="Evaluate a DEMO3 run's checkpoint on seeded episodes of its task.",
    )
    parser.add_argument("path", metavar="RUN_DIR_OR_CHECKPOINT",
                        help="a run folder of demo3_agent.train (its checkpoint.pt is "
                        "evaluated) or one of its checkpoint files")  # fmt: skip
    parser.add_argument("--episodes", type=int, default=None,
                        help="episodes to run (default: the run's --eval-episodes)")  # fmt: skip
    parser.add_argument("--seed", type=int, default=None,
                        help="seed of the first episode, +1 per episode (default: the "
                        "run's evaluation seed, the episodes its eval.csv reports)")  # fmt: skip
    parser.add_argument("--video", default=None, metavar="PATH",
                        help="write the first episode as an mp4 here")  # fmt: skip
    parser.add_argument("--policy", choices=POLICIES, default="planner",
                        help="who acts: the MPPI planner (as in the run's eval/success_rate) "
                        "or the policy prior alone (eval/pi_success_rate)")  # fmt: skip
    parser.add_argument("--side-by-side", type=int, default=None, metavar="N",
                        help="episodes run at once, one batched search per step (default: "
                        "the run's --eval-side-by-side)")  # fmt: skip
    parser.add_argument("--device", default=None,
                        help="auto, cpu, cuda, ... (default: the run's --device)")  # fmt: skip
    return parser


def main(argv: list[str] | None = None) -> int:
    """The command line; prints the success rate and max stage (exit status 1, with the
    message, for a missing or unreadable run, config or checkpoint)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.episodes is not None and args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    if args.side_by_side is not None and args.side_by_side < 1:
        parser.error(f"--side-by-side must be >= 1, got {args.side_by_side}")
    with training_errors(parser) as failed:
        result = evaluate_run(args.path, episodes=args.episodes, seed=args.seed,
                              policy=args.policy, video=args.video, device=args.device,
                              side_by_side=args.side_by_side)  # fmt: skip
    if failed:
        return failed.code
    last_seed = result["seed"] + result["episodes"] - 1
    print(
        f"{result['task']} {result['mode']} seed {result['run_seed']}, {result['policy']} at "
        f"step {result['step']}: success rate {result['success_rate']:.2f} over "
        f"{result['episodes']} episodes (seeds {result['seed']}-{last_seed}), max stage "
        f"{result['max_stage']:.2f} of {result['num_stages']}, return {result['return']:.1f}"
    )
    if args.video is not None:
        print(f"video: {result['video'] or 'not written (no camera frames)'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
