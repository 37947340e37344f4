"""Train DEMO3 (or its ablations) on a StageGym task: ``python -m demo3_agent.train``.

Phase 1 clones the demos (policy + encoder), evaluating in the env and keeping the best
evaluation (early stopping). Phase 2 seeds the replay for ``seed_steps`` interactions (the
frozen BC policy, or random actions without pretraining), optionally runs a burst of
``seed_steps * utd`` updates, then interacts: the frozen BC policy acts with probability
``1 - alpha`` (``alpha = min(1, alpha0 * t)``), the planner otherwise; every update draws
``demo_ratio`` of its batch from the demos and trains the world model, the policy and the
stage discriminators (``Demo3Config.schedule`` sets how).

Resuming (``--resume``) continues from the last checkpoint, exactly: its agent, its step and
episode count, its evaluation curve. The agent is checkpointed at episode ends (every
``checkpoint_every`` steps, after phase 1 and at the end of the budget) and every finished
episode is written to ``episodes/`` at once, but what a killed run did after its checkpoint
(episodes, log rows, evaluations) belongs to an agent that is gone: it is dropped and done
again, so that ``results.json``'s curve and ``eval.csv`` hold every evaluation once, in
order, and the CSV logs' step column increases (rows past the checkpoint's step are cut).
The checkpoint before the latest is kept (``checkpoint.prev.pt``); a resume falls back to it,
with a warning, when the latest is unreadable. One trainer at a time holds the run folder
(:mod:`stagegym.runlock`).

Outputs in ``runs/<name>/``: ``config.json``, ``train.csv``/``eval.csv``/``bc.csv`` and
TensorBoard logs, ``checkpoint.pt``/``checkpoint.prev.pt``, ``episodes/``,
``videos/eval_<step>.mp4``, ``learned_reward_<step>.png``, ``results.json`` and
``success.png`` (success rate vs interactions).
"""

from __future__ import annotations

import argparse
import random
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from tqdm.auto import tqdm

import stagegym
from demo3_agent.agent import Demo3Agent
from demo3_agent.buffer import EpisodeBuffer, sample_stage_states
from demo3_agent.config import Demo3Config
from demo3_agent.logger import Logger
from stagegym.atomic import write_json
from stagegym.checkpoints import CheckpointError, commit, load_latest, reading
from stagegym.core import is_image_key
from stagegym.dataclass_cli import parse_config, training_errors, training_parser
from stagegym.evaluation import evaluate_policy, plot_success, scalar_metrics, write_results
from stagegym.runlock import RunLock

__all__ = ["evaluate", "main", "make_env", "train"]


def _seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def make_env(cfg: Demo3Config, **overrides: Any) -> gym.Env:
    """The task as the agent sees it (``obs="state"`` drops the cameras)."""
    kwargs: dict[str, Any] = {}
    if cfg.obs == "state":
        kwargs.update(obs_mode="state", cameras=())
    if cfg.image_size is not None and cfg.obs == "rgb":
        kwargs["image_size"] = cfg.image_size
    kwargs.update(overrides)
    return gym.make(stagegym.get_spec(cfg.task).id, **kwargs)


def agent_obs_shapes(env: gym.Env, cfg: Demo3Config) -> dict[str, tuple[int, ...]]:
    """Observation keys the agent encodes: cameras + proprio (+ goal), or the state vector."""
    spaces = env.observation_space.spaces
    if cfg.obs == "state":
        keys = ["state"] + (["goal"] if "goal" in spaces else [])
    else:
        keys = [k for k in spaces if k != "state"]
    return {k: tuple(spaces[k].shape) for k in keys}


def load_demos(cfg: Demo3Config, keys: list[str], image_size: int | None) -> list[dict[str, Any]]:
    """The demos as buffer episodes, rendered at the agent's cameras / size if needed."""
    from stagegym.demos import load

    spec = stagegym.get_spec(cfg.task)
    source = cfg.demos or spec.id
    if cfg.obs == "state":
        ds = load(source, obs_mode="state", cameras=[], progress=True)
    else:
        ds = load(source, image_size=image_size, progress=True)
    count = cfg.num_demos if cfg.num_demos is not None else (spec.paper_demos or len(ds))
    episodes = []
    for i in range(min(count, len(ds))):
        ep = ds[i]
        missing = [k for k in keys if k not in ep.observations]
        if missing:
            raise KeyError(f"{ds.path}: demos lack observation keys {missing}")
        episodes.append(
            {
                "obs": {k: ep.observations[k] for k in keys},
                "action": ep.actions,
                "reward": ep.rewards,
            }
        )
    if not episodes:
        raise ValueError(f"{ds.path}: no demonstrations to train on")
    return episodes


def evaluate(
    agent: Demo3Agent,
    env: gym.Env,
    episodes: int,
    seed: int,
    *,
    use_bc: bool = False,
    plan: bool = True,
    video_path: Path | None = None,
) -> dict[str, Any]:
    """Success rate, max stage and return over ``episodes`` seeded evaluation episodes of
    the planner, the policy prior (``plan=False``) or the frozen BC policy (``use_bc``)."""
    return evaluate_policy(
        lambda obs, t: agent.act(obs, t0=t == 0, eval_mode=True, use_bc=use_bc, plan=plan),
        env,
        episodes,
        seed,
        video_path=video_path,
    )


def _save_checkpoint(agent: Demo3Agent, state: Mapping[str, Any], path: Path) -> None:
    """Write the checkpoint atomically; the one it replaces becomes ``checkpoint.prev.pt``."""
    tmp = path.with_name(path.name + ".partial")
    torch.save({"agent": agent.state_dict(), "state": dict(state)}, tmp)
    commit(tmp, path)


def _load_checkpoint(agent: Demo3Agent, path: Path) -> dict[str, Any]:
    """Load ``path`` into ``agent``; returns the checkpoint's loop state."""
    with reading(path, "checkpoint"):
        ckpt = torch.load(path, map_location=agent.device, weights_only=False)
        if not isinstance(ckpt, dict) or not {"agent", "state"} <= ckpt.keys():
            raise ValueError("not a DEMO3 checkpoint (no 'agent' and 'state' entries)")
    try:
        agent.load_state_dict(ckpt["agent"])
    except (RuntimeError, KeyError, ValueError) as exc:
        raise CheckpointError(
            f"{path}: does not fit this agent (another model size or task?): {exc}"
        ) from exc
    return ckpt["state"]


def _restore_episodes(folder: Path, state: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The checkpoint's episodes; the ones a killed run wrote after it are removed (the
    resumed run collects them again, with the checkpoint's agent)."""
    count = int(state["episode"])
    later = [p for p in folder.glob("episode_*.npz") if int(p.stem.split("_")[1]) >= count]
    later += list(folder.glob(".episode_*.tmp.npz"))  # a kill mid-write
    for path in later:
        path.unlink()
    if later:
        where = f"the checkpoint at step {state['step']}" if count else "the start (no checkpoint)"
        print(
            f"resuming from {where}: dropped {len(later)} episode file(s) written after it",
            file=sys.stderr,
        )
    episodes = EpisodeBuffer.load_episodes(folder, count)
    steps = sum(len(e["action"]) for e in episodes)
    if steps != state["step"]:
        raise CheckpointError(
            f"{folder}: the checkpoint's {count} episodes hold {steps} steps, not its "
            f"{state['step']} (episode files from another run?)"
        )
    return episodes


def _plot_learned_reward(agent: Demo3Agent, episodes: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.2))
    for i, ep in enumerate(episodes):
        obs = {k: v[1:] for k, v in ep["obs"].items()}  # the states each reward was earned in
        dense = agent.learned_reward(obs, ep["reward"])
        label = ep.get("label", f"episode {i}")
        ax.plot(dense, label=label)
    ax.set_xlabel("step")
    ax.set_ylabel("stage reward + learned term")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _mix(a: Mapping[str, np.ndarray], b: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {k: np.concatenate([a[k], b[k]]) for k in a}


def train(cfg: Demo3Config, *, resume: bool = False, progress: bool = True) -> dict[str, Any]:
    """Run both phases; returns the results summary (also written to ``results.json``).

    Raises :class:`~stagegym.runlock.RunLockedError` while another trainer holds the run
    folder and :class:`~stagegym.checkpoints.CheckpointError` when no checkpoint (or an
    episode file it needs) can be read."""
    run_dir = Path(cfg.run_dir) / cfg.name
    with RunLock(run_dir):
        return _train(cfg, run_dir, resume=resume, progress=progress)


def _train(cfg: Demo3Config, run_dir: Path, *, resume: bool, progress: bool) -> dict[str, Any]:
    ckpt_path = run_dir / "checkpoint.pt"
    checkpoints = [ckpt_path, run_dir / "checkpoint.prev.pt"]
    earlier = any(p.exists() for p in checkpoints) or (run_dir / "episodes").exists()
    if earlier and not resume:
        raise FileExistsError(
            f"{run_dir} holds an earlier run: pass --resume to continue it, or another --run-name"
        )
    write_json(run_dir / "config.json", cfg.to_dict())
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    _seed_everything(cfg.seed)

    env, eval_env = make_env(cfg), make_env(cfg)
    spec = stagegym.get_spec(cfg.task)
    shapes = agent_obs_shapes(env, cfg)
    keys = list(shapes)
    image_size = next((s[0] for k, s in shapes.items() if is_image_key(k)), None)
    agent = Demo3Agent(cfg, shapes, env.action_space.shape[0], spec.num_stages)

    uses_demos = cfg.pretrain or cfg.demo_oversampling or cfg.learned_reward
    demo_buffer = EpisodeBuffer(10**9, seed=cfg.seed + 1, keys=keys)
    replay = EpisodeBuffer(cfg.buffer_size, seed=cfg.seed + 2, keys=keys)
    if uses_demos:
        demo_episodes = load_demos(cfg, keys, image_size)
        demo_buffer.extend(demo_episodes)
        if not cfg.demo_oversampling:  # demos enter the replay once, sampled uniformly
            replay.extend(demo_episodes)
    else:
        demo_episodes = []

    state: dict[str, Any] = {"phase1_done": not cfg.pretrain, "step": 0, "episode": 0,
                             "curve": [], "bc_best": None, "bc_eval": None}  # fmt: skip
    loaded = resume and any(p.exists() for p in checkpoints)
    if loaded:
        ckpt_state, _ = load_latest(ckpt_path, lambda p: _load_checkpoint(agent, p))
        state.update(ckpt_state)
    episodes_dir = run_dir / "episodes"
    if resume:
        replay.extend(_restore_episodes(episodes_dir, state))
    # the logs keep what the checkpoint saw: phase 1 whole once it is done, phase 2 to its step
    keep = {"bc": None} if state["phase1_done"] and loaded else {}
    if loaded:
        keep.update({"train": state["step"], "eval": state["step"], "misc": state["step"]})
    logger = Logger(run_dir, keep_until=keep)
    if loaded and state["curve"]:  # what a killed run wrote after its checkpoint goes
        write_results(run_dir, _results(cfg, spec.id, state, state.get("hours_per_100k", 0.0)))
    eval_seed = 10**6 + cfg.seed * 1000

    # ---------------------------------------------------------------- phase 1: BC
    if not state["phase1_done"]:
        best, best_state, stale = -1.0, None, 0
        bar = tqdm(range(1, cfg.bc_steps + 1), desc="phase 1: BC", disable=not progress)
        for step in bar:
            metrics = agent.bc_update(demo_buffer.sample(cfg.batch_size, 1))
            if step % 100 == 0:
                logger.log(step, metrics)
                bar.set_postfix(loss=f"{metrics['bc/loss']:.3f}")
            if step % cfg.bc_eval_every == 0 or step == cfg.bc_steps:
                # the policy itself is evaluated: the world model is not trained in phase 1
                result = evaluate(agent, eval_env, cfg.eval_episodes, eval_seed, use_bc=True)
                logger.log(step, scalar_metrics(result, "bc/eval"))
                score = result["success_rate"] + 1e-3 * result["max_stage"]
                if score > best:
                    best, stale = score, 0
                    state["bc_eval"] = result
                    best_state = {
                        k: v.detach().clone() for k, v in agent.model.state_dict().items()
                    }
                else:
                    stale += 1
                bar.set_postfix(loss=f"{metrics['bc/loss']:.3f}", success=result["success_rate"])
                if stale >= cfg.bc_patience:
                    break
        if best_state is not None:
            agent.model.load_state_dict(best_state)
        agent.freeze_bc_policy()
        state["phase1_done"], state["bc_best"] = True, best
        _save_checkpoint(agent, state, ckpt_path)

    # ---------------------------------------------------------------- phase 2
    seed_steps = int(cfg.seed_steps or 0)
    rng = np.random.default_rng(cfg.seed + 3)
    disc_rng = np.random.default_rng(cfg.seed + 4)

    def update() -> dict[str, float]:
        batch, num_demo = _sample_batch(cfg, replay, demo_buffer)
        disc_batch = None
        if cfg.learned_reward and cfg.disc_balanced:
            disc_batch = sample_stage_states(
                [b for b in (demo_buffer, replay) if len(b)],
                cfg.batch_size // 2,
                spec.num_stages,
                disc_rng,
            )
        return agent.update(batch, num_demo=num_demo, disc_batch=disc_batch)

    last_ckpt = state["step"]
    # stored since evaluations happen at episode ends, past their multiple of eval_every
    next_eval = state.get("next_eval", (state["step"] // cfg.eval_every + 1) * cfg.eval_every)
    bar = tqdm(total=cfg.steps, initial=state["step"], desc=f"phase 2: {cfg.mode}",
               disable=not progress)  # fmt: skip
    started, first_step = time.time(), state["step"]
    updates_owed = 0.0
    metrics: dict[str, float] = {}
    while state["step"] < cfg.steps:
        obs, info = env.reset(seed=cfg.seed * 100_000 + state["episode"])
        episode = {"obs": {k: [obs[k]] for k in keys}, "action": [], "reward": []}
        done, t = False, 0
        while not done:
            step = state["step"]
            alpha = min(1.0, float(cfg.alpha0) * step)
            if step < seed_steps and cfg.seed_policy == "random":
                action = env.action_space.sample()
            elif agent.bc_model is not None and (step < seed_steps or rng.random() >= alpha):
                action = agent.act(obs, use_bc=True)
                if cfg.bc_noise:
                    noise = rng.normal(0.0, cfg.bc_noise, action.shape)
                    action = np.clip(action + noise, -1.0, 1.0).astype(np.float32)
            else:
                action = agent.act(obs, t0=t == 0)
            obs, _, terminated, truncated, info = env.step(action)
            for k in keys:
                episode["obs"][k].append(obs[k])
            episode["action"].append(np.asarray(action, np.float32))
            episode["reward"].append(float(info["stage"]))
            done = terminated or truncated
            state["step"] += 1
            t += 1
            bar.update(1)
            can_sample = len(replay) > 0 or (cfg.demo_oversampling and len(demo_buffer) > 0)
            if state["step"] >= seed_steps and can_sample:
                updates_owed += cfg.utd
                if state["step"] == seed_steps and cfg.seed_burst and seed_steps:
                    # the world model learns the seed data before the planner ever acts
                    updates_owed += seed_steps * cfg.utd
                    bar.set_description(f"phase 2: {cfg.mode} (seed-data burst)")
                while updates_owed >= 1:
                    updates_owed -= 1
                    metrics = update()
                bar.set_description(f"phase 2: {cfg.mode}")
                if state["step"] % 100 == 0 and metrics:
                    logger.log(state["step"], {**metrics, "train/alpha": alpha})
        finished_episode = {
            "obs": {k: np.stack(v) for k, v in episode["obs"].items()},
            "action": np.stack(episode["action"]),
            "reward": np.asarray(episode["reward"], np.float32),
        }
        EpisodeBuffer.save_episode(episodes_dir, state["episode"], finished_episode)
        replay.add(finished_episode)
        state["episode"] += 1
        episode_metrics = {
            "train/episode_success": float(info["success"]),
            "train/episode_max_stage": float(info["max_stage"]),
        }
        logger.log(state["step"], episode_metrics)
        bar.set_postfix(success=info["success"], stage=info["max_stage"])
        if state["step"] >= next_eval or state["step"] >= cfg.steps:
            while next_eval <= state["step"]:  # one evaluation, however long the episode
                next_eval += cfg.eval_every
            state["next_eval"] = next_eval
            video = run_dir / "videos" / f"eval_{state['step']}.mp4" if cfg.save_video else None
            result = evaluate(agent, eval_env, cfg.eval_episodes, eval_seed, video_path=video)
            prior = evaluate(agent, eval_env, cfg.eval_episodes, eval_seed, plan=False)
            result.update({f"pi_{k}": v for k, v in prior.items()})
            result["step"] = state["step"]
            state["curve"].append(result)
            logger.log(state["step"], scalar_metrics(result, "eval"))
            # the curve so far, for a report on a sweep still running (not complete yet)
            hours = _hours_per_100k(started, state["step"] - first_step)
            state["hours_per_100k"] = hours
            write_results(run_dir, _results(cfg, spec.id, state, hours))
            if cfg.learned_reward and demo_episodes:
                plot_eps = [dict(demo_episodes[0], label="demo (success)"),
                            dict(finished_episode, label="latest rollout")]  # fmt: skip
                _plot_learned_reward(
                    agent, plot_eps, run_dir / f"learned_reward_{state['step']}.png"
                )
        if state["step"] - last_ckpt >= cfg.checkpoint_every or state["step"] >= cfg.steps:
            _save_checkpoint(agent, state, ckpt_path)
            last_ckpt = state["step"]
    bar.close()
    results = _results(cfg, spec.id, state, _hours_per_100k(started, state["step"] - first_step))
    write_results(run_dir, results)
    if state["curve"]:
        plot_success(
            state["curve"],
            run_dir / "success.png",
            f"{spec.name} ({cfg.mode}, seed {cfg.seed})",
            spec.num_stages,
            label="planner",
            start=state.get("bc_eval"),
        )
    logger.close()
    env.close()
    eval_env.close()
    return results


def _hours_per_100k(started: float, steps_run: int) -> float:
    """Wall clock of this process's phase-2 steps (evaluations included) per 100k steps."""
    return (time.time() - started) / 3600 / max(steps_run, 1) * 100_000


def _results(
    cfg: Demo3Config, task_id: str, state: Mapping[str, Any], hours_per_100k: float
) -> dict[str, Any]:
    """The ``results.json`` content (:mod:`stagegym.evaluation`'s fields + DEMO3's own)."""
    return {
        "task": task_id,
        "method": cfg.mode,
        "mode": cfg.mode,
        "seed": cfg.seed,
        "steps": state["step"],
        "budget": cfg.steps,
        "complete": state["step"] >= cfg.steps,
        "final": state["curve"][-1] if state["curve"] else None,
        "curve": state["curve"],
        "bc_best": state["bc_best"],
        "bc_eval": state.get("bc_eval"),
        "hours_per_100k": hours_per_100k,
        "device": Demo3Agent.describe_device(cfg),
    }


def _sample_batch(
    cfg: Demo3Config, replay: EpisodeBuffer, demos: EpisodeBuffer
) -> tuple[dict[str, np.ndarray], int]:
    """A training batch and how many of its first rows are demo slices."""
    if not cfg.demo_oversampling or len(demos) == 0:
        return replay.sample(cfg.batch_size, cfg.horizon), 0
    if len(replay) == 0:
        return demos.sample(cfg.batch_size, cfg.horizon), cfg.batch_size
    n_demo = round(cfg.batch_size * cfg.demo_ratio)
    batch = _mix(
        demos.sample(n_demo, cfg.horizon), replay.sample(cfg.batch_size - n_demo, cfg.horizon)
    )
    return batch, n_demo


def build_parser() -> argparse.ArgumentParser:
    return training_parser(
        "python -m demo3_agent.train", __doc__.splitlines()[0], Demo3Config, skip=("extra",)
    )


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    cfg, args = parse_config(parser, Demo3Config, argv)
    with training_errors(parser) as failed:
        results = train(cfg, resume=args.resume, progress=not args.no_progress)
    if failed:
        return failed.code
    final = results["final"] or {}
    run_dir = Path(cfg.run_dir) / cfg.name
    bc = results.get("bc_eval") or {}
    nan = float("nan")
    print(
        f"{results['task']} {cfg.mode} seed {cfg.seed}: {results['steps']} steps, final success "
        f"rate {final.get('success_rate', nan):.2f}, max stage {final.get('max_stage', nan):.2f} "
        f"(policy prior: success {final.get('pi_success_rate', nan):.2f}; phase-1 BC policy: "
        f"success {bc.get('success_rate', nan):.2f}, max stage {bc.get('max_stage', nan):.2f}); "
        f"{results['hours_per_100k']:.1f} h per 100k steps on {Demo3Agent.describe_device(cfg)}"
    )
    print(f"results in {run_dir}: success.png, results.json, videos/, train.csv, eval.csv, tb/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
