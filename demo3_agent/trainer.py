"""The DEMO3 training loop: :class:`Trainer` runs both phases of one run in its folder.

Phase 1 (:meth:`Trainer.pretrain_bc`) clones the demos (policy + encoder), evaluating the
policy in the env and keeping the best evaluation (early stopping). Phase 2
(:meth:`Trainer.interact`) seeds the replay for ``seed_steps`` interactions (the frozen BC
policy, or random actions without pretraining), optionally runs a burst of
``seed_steps * utd`` updates, then interacts: the frozen BC policy acts with probability
``1 - alpha`` (``alpha = min(1, alpha0 * t)``), the planner otherwise; every update draws
``demo_ratio`` of its batch from the demos and trains the world model, the policy and the
stage discriminators (``Demo3Config.schedule`` sets how).

A resumed trainer continues from the last checkpoint, exactly: its agent, its step and
episode count, its evaluation curve and its random streams, so that it trains on as the run
would have without the stop; its configuration must repeat the run's in every field
but the budget, logging and hardware ones (``config.RESUMABLE_FIELDS``), else a
:class:`~stagegym.errors.DifferentRunError` names the fields. The agent is checkpointed at
episode ends (every ``checkpoint_every`` steps, after phase 1 and at the end of the budget)
and every finished episode is written to ``episodes/`` at once, but what a killed run did
after its checkpoint (episodes, log rows, evaluations) belongs to an agent that is gone: it
is dropped and done again, so that ``results.json``'s curve and ``eval.csv`` hold every
evaluation once, in order, and the CSV logs' step column increases (rows past the
checkpoint's step are cut). The checkpoint before the latest is kept
(``checkpoint.prev.pt``); a resume falls back to it, with a warning, when the latest is
unreadable.
"""

from __future__ import annotations

import json
import pickle
import random
import re
import sys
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
from demo3_agent.evaluator import Evaluator, evaluate
from demo3_agent.layers import fused_compile_seconds
from demo3_agent.logger import Logger
from stagegym import training
from stagegym.atomic import ensure_free_space, write_errors, write_json
from stagegym.checkpoints import load_latest, reading
from stagegym.core import is_image_key
from stagegym.devices import configure_process
from stagegym.errors import CheckpointError, DifferentRunError
from stagegym.evaluation import (
    plot_success,
    scalar_metrics,
    write_results,
)

__all__ = [
    "Trainer",
    "agent_obs_shapes",
    "evaluate",
    "load_checkpoint",
    "load_demos",
    "plain_state",
    "sample_batch",
]


def agent_obs_shapes(env: gym.Env, cfg: Demo3Config) -> dict[str, tuple[int, ...]]:
    """Observation keys the agent encodes: cameras + proprio (+ goal), or the state vector."""
    spaces = env.observation_space.spaces
    if cfg.obs == "state":
        keys = ["state"] + (["goal"] if "goal" in spaces else [])
    else:
        keys = [k for k in spaces if k != "state"]
    return {k: tuple(spaces[k].shape) for k in keys}


def load_demos(cfg: Demo3Config, keys: list[str], image_size: int | None) -> list[dict[str, Any]]:
    """The demos (:func:`stagegym.training.load_demos`) as buffer episodes of the agent's
    observation ``keys``, rendered at its image size if needed."""
    episodes = []
    for ep in training.load_demos(cfg, image_size=image_size, progress=True):
        missing = [k for k in keys if k not in ep.observations]
        if missing:
            raise KeyError(f"demos of {cfg.demos or cfg.task}: no observation keys {missing}")
        episodes.append(
            {
                "obs": {k: ep.observations[k] for k in keys},
                "action": ep.actions,
                "reward": ep.rewards,
            }
        )
    return episodes


def sample_batch(
    cfg: Demo3Config, replay: EpisodeBuffer, demos: EpisodeBuffer
) -> tuple[dict[str, np.ndarray], int]:
    """A training batch and how many of its first rows are demo slices (``demo_ratio`` of
    the batch with ``demo_oversampling``, else none)."""
    if not cfg.demo_oversampling or len(demos) == 0:
        return replay.sample(cfg.batch_size, cfg.horizon), 0
    if len(replay) == 0:
        return demos.sample(cfg.batch_size, cfg.horizon), cfg.batch_size
    n_demo = round(cfg.batch_size * cfg.demo_ratio)
    from_demos = demos.sample(n_demo, cfg.horizon)
    from_replay = replay.sample(cfg.batch_size - n_demo, cfg.horizon)
    return {k: np.concatenate([from_demos[k], from_replay[k]]) for k in from_demos}, n_demo


def load_checkpoint(agent: Demo3Agent, path: Path) -> dict[str, Any]:
    """Load the DEMO3 checkpoint ``path`` (``{"agent": ..., "state": ...}``, as
    :meth:`Trainer.save_checkpoint` writes it) into ``agent``; returns its loop state, with
    the training's random streams under ``"random"`` and, in phase 1, the best BC model so
    far under ``"bc_best_model"`` where the checkpoint has them. A
    missing, unreadable or foreign file, or one of another agent, is a
    :class:`~stagegym.checkpoints.CheckpointError` naming it.

    The file is read with ``torch.load(weights_only=True)``: tensors and plain values (dicts,
    lists, numbers, strings) only, so a checkpoint that carries pickled code (a
    ``__reduce__`` payload) is refused, and nothing of it runs."""
    with reading(path, "checkpoint"):
        try:
            ckpt = torch.load(path, map_location=agent.device, weights_only=True)
        except pickle.UnpicklingError as exc:
            if not _UNSAFE.search(str(exc)):
                raise  # a corrupt file: reading() says so
            raise CheckpointError(
                f"{path}: refused: it holds pickled Python objects besides tensors and plain "
                f"values ({_unsafe_global(exc)}), and unpickling them could run any code; "
                "DEMO3 writes none (a checkpoint from elsewhere, or from a StageGym before "
                "weights-only checkpoints, is not loaded)"
            ) from None
        if not isinstance(ckpt, dict) or not {"agent", "state"} <= ckpt.keys():
            raise ValueError("not a DEMO3 checkpoint (no 'agent' and 'state' entries)")
    try:
        agent.load_state_dict(ckpt["agent"])
    except (RuntimeError, KeyError, ValueError) as exc:
        raise CheckpointError(
            f"{path}: does not fit this agent (another model size or task?): {exc}"
        ) from exc
    state = dict(ckpt["state"])
    for extra in ("random", "bc_best_model"):  # a checkpoint of an earlier version has none
        if extra in ckpt:
            state[extra] = ckpt[extra]
    return state


#: what torch's weights-only unpickler says of an object it will not build (a corrupt file
#: gives "Unsupported operand" and the like instead)
_UNSAFE = re.compile(r"GLOBAL|Unsupported class|Can only build|REDUCE|BUILD")


def _unsafe_global(exc: BaseException) -> str:
    """The global torch's weights-only unpickler refused, from its message."""
    found = re.search(r"GLOBAL ([\w.]+)", str(exc))
    return f"it names {found.group(1)}" if found else "see torch.load's weights_only"


def plain_state(state: Mapping[str, Any]) -> dict[str, Any]:
    """``state`` as JSON-safe plain values (numpy scalars and arrays become numbers and
    lists), which ``torch.load(weights_only=True)`` reads back.

    Example:
        >>> plain_state({"curve": [{"success_rate": np.float64(0.5), "successes": np.ones(2)}]})
        {'curve': [{'success_rate': 0.5, 'successes': [1.0, 1.0]}]}
    """

    def default(value: Any) -> Any:
        if isinstance(value, np.ndarray | np.generic):
            return value.tolist()
        if isinstance(value, Path):
            return str(value)
        raise TypeError(f"checkpoint state value {value!r} is not a plain value")

    return json.loads(json.dumps(dict(state), default=default))


def _tensor_bytes(value: Any) -> int:
    """The bytes of the tensors in ``value`` (nested dicts, lists and tuples): about what
    ``torch.save`` writes of it."""
    if isinstance(value, torch.Tensor):
        return value.nelement() * value.element_size()
    if isinstance(value, Mapping):
        return sum(_tensor_bytes(v) for v in value.values())
    if isinstance(value, list | tuple):
        return sum(_tensor_bytes(v) for v in value)
    return 0


def _seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def _restore_episodes(folder: Path, state: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The checkpoint's episodes; the ones a killed run wrote after it are removed (the
    resumed run collects them again, with the checkpoint's agent)."""
    count = int(state["episode"])
    later = [p for p in folder.glob("episode_*.npz") if int(p.stem.split("_")[1]) >= count]
    later += list(folder.glob(".episode_*"))  # temporary files of a write a kill cut short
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


class Trainer:
    """One DEMO3 run in ``run_dir``: :meth:`run` is :meth:`pretrain_bc` (unless done),
    :meth:`interact` and :meth:`finish`. The caller holds the folder's
    :class:`~stagegym.runlock.RunLock` (:func:`demo3_agent.train.train` does).

    Building it checks the folder (an earlier run needs ``resume``), writes
    ``config.json``, makes the envs, the agent and the buffers, and on ``resume`` loads the
    last readable checkpoint and the episodes it had seen.

    Example (random seeding, one update and one evaluation: a few seconds):
        >>> import tempfile
        >>> cfg = Demo3Config(task="StageGym/ToyPickPlace-v0", mode="tdmpc2", obs="state",
        ...                   model_size="1M", latent_dim=32, mlp_dim=64, enc_dim=32, num_q=2,
        ...                   num_samples=16, num_elites=4, num_pi_trajs=4, iterations=2,
        ...                   batch_size=16, device="cpu", steps=100, seed_steps=100,
        ...                   seed_burst=False, eval_every=100, eval_episodes=1)
        >>> results = Trainer(cfg, Path(tempfile.mkdtemp()), progress=False).run()
        >>> results["steps"], [point["step"] for point in results["curve"]], results["complete"]
        (100, [100], True)
    """

    def __init__(
        self, cfg: Demo3Config, run_dir: Path, *, resume: bool = False, progress: bool = True
    ) -> None:
        self.cfg, self.run_dir, self.progress = cfg, Path(run_dir), progress
        self.checkpoint_file = self.run_dir / "checkpoint.pt"
        self.episodes_dir = self.run_dir / "episodes"
        checkpoints = [self.checkpoint_file, self.run_dir / "checkpoint.prev.pt"]
        training.refuse_earlier_run(self.run_dir, [*checkpoints, self.episodes_dir], resume)
        if resume:
            training.check_same_run(cfg, self.run_dir, Demo3Config.identity_fields())
        configure_process(cfg.device, threads=cfg.threads, keep_memory=cfg.keep_freed_memory)
        _seed_everything(cfg.seed)

        # the training env pays the reward the agent learns from; evaluations count success
        self.env = training.make_env(cfg, reward_mode=cfg.reward_mode)
        self.env.action_space.seed(cfg.seed + 5)  # random seeding's actions
        # the evaluation episodes run side by side, one env each
        width = min(cfg.eval_side_by_side, cfg.eval_episodes)
        self.eval_envs = [training.make_env(cfg) for _ in range(width)]
        self.spec = stagegym.get_spec(cfg.task)
        self.num_stages = self.env.unwrapped.num_stages  # the task's, or at cfg.stages
        shapes = agent_obs_shapes(self.env, cfg)
        self.keys = list(shapes)
        action_dim = self.env.action_space.shape[0]
        self.agent = Demo3Agent(cfg, shapes, action_dim, self.num_stages)
        self._build_buffers(next((s[0] for k, s in shapes.items() if is_image_key(k)), None))
        self.eval_seed = training.eval_seed(cfg)
        demo = self.demo_episodes[0] if self.demo_episodes else None
        self.evaluator = Evaluator(cfg, self.run_dir, self.num_stages, self.eval_envs, demo=demo)
        self.seed_steps = int(cfg.seed_steps or 0)
        self.rng = np.random.default_rng(cfg.seed + 3)  # who acts, the BC policy's noise
        self.disc_rng = np.random.default_rng(cfg.seed + 4)  # the discriminators' batches

        self.state: dict[str, Any] = {
            "phase1_done": not cfg.pretrain,
            "step": 0,
            "episode": 0,
            "curve": [],
            "bc_best": None,
            "bc_eval": None,
        }
        loaded = resume and any(p.exists() for p in checkpoints)
        if resume and not loaded:
            training.nothing_to_resume(self.run_dir)
        random_state = None
        #: phase 1's best BC model so far (its parameters), while phase 1 runs
        self._bc_best_model: dict[str, torch.Tensor] | None = None
        if loaded:
            self.state.update(load_latest(self.checkpoint_file, self._load_checkpoint)[0])
            random_state = self.state.pop("random", None)
            self._bc_best_model = self.state.pop("bc_best_model", None)
            self._check_budget()
        # after the checks: a refused resume leaves the run's configuration as it was
        write_json(self.run_dir / "config.json", cfg.to_dict())
        if resume:
            start = 0
            for episode in _restore_episodes(self.episodes_dir, self.state):
                self.replay.add(episode, negatives=self.lends_negatives(start))
                start += len(episode["action"])
        # phase 1 logs against BC updates: TensorBoard says so in the tags (bc_by_bc_step/...)
        self.logger = Logger(
            self.run_dir, keep_until=self._kept_log_steps(loaded), axes={"bc": "bc_step"}
        )
        if loaded and self.state["curve"]:  # what a killed run wrote after its checkpoint goes
            write_results(self.run_dir, self.results(self.state.get("hours_per_100k", 0.0)))
        self._last_checkpoint = self.state["step"]
        self._updates_owed = 0.0
        self._metrics: dict[str, float] = {}
        self.clock = self._run_clock()
        self._bar: tqdm | None = None
        if random_state is not None:  # last: building the trainer draws nothing after this
            self._restore_random_state(random_state)

    def _check_budget(self) -> None:
        """A resume cannot undo steps: a ``--steps`` budget below the checkpoint's step is a
        :class:`~stagegym.errors.DifferentRunError` (the run keeps its own)."""
        done = int(self.state["step"])
        if self.cfg.steps < done:
            self.close_envs()
            raise DifferentRunError(
                f"{self.run_dir}: --steps {self.cfg.steps} is below the {done} steps this run "
                f"has done; a resume cannot undo steps: pass --steps {done} or more (the "
                "budget to continue to), or another --run-name for a shorter run"
            )

    def _run_clock(self) -> training.RunClock:
        """Phase 2's clock, carrying what earlier processes of the run timed (so a resumed
        run's ``hours_per_100k`` is the whole run's speed). A checkpoint of an earlier
        version recorded only its last figure: that stands for its steps."""
        state = self.state
        seconds, steps = state.get("phase2_seconds"), state.get("phase2_steps")
        if seconds is None:
            steps = int(state["step"]) if state.get("hours_per_100k") else 0
            seconds = float(state.get("hours_per_100k") or 0.0) * 3600 * steps / 100_000
        return training.RunClock(state["step"], seconds_before=seconds, steps_before=steps)

    def _build_buffers(self, image_size: int | None) -> None:
        """The demo buffer and the replay; the demos enter the replay too (once, sampled
        uniformly) without ``demo_oversampling``."""
        cfg = self.cfg
        labels = {"disc_window": cfg.disc_window, "disc_target": cfg.disc_target,
                  "disc_discount": cfg.disc_progress_discount}  # fmt: skip
        self.demo_buffer = EpisodeBuffer(10**9, seed=cfg.seed + 1, keys=self.keys, **labels)
        self.replay = EpisodeBuffer(cfg.buffer_size, seed=cfg.seed + 2, keys=self.keys, **labels)
        self.demo_episodes: list[dict[str, Any]] = []
        if cfg.pretrain or cfg.demo_oversampling or cfg.learned_reward:
            self.demo_episodes = load_demos(cfg, self.keys, image_size)
            self.demo_buffer.extend(self.demo_episodes)
            for episode in self.demo_episodes:
                self.agent.observe(episode["obs"])
            if not cfg.demo_oversampling:
                self.replay.extend(self.demo_episodes)

    def _kept_log_steps(self, loaded: bool) -> dict[str, int | None]:
        """What the CSV logs keep of a resumed run: what its checkpoint saw (phase 1 whole
        once it is done, else up to the checkpoint's BC step; phase 2 up to its step)."""
        if not loaded:
            return {}
        bc_step = (self.state.get("bc_progress") or {}).get("step", 0)
        keep: dict[str, int | None] = {"bc": None if self.state["phase1_done"] else bc_step}
        step = self.state["step"]
        return {**keep, "train": step, "eval": step, "misc": step, "reward": step}

    # ---------------------------------------------------------------- the run
    def run(self) -> dict[str, Any]:
        """Both phases to the budget; returns the results (also in ``results.json``)."""
        if not self.state["phase1_done"]:
            self.pretrain_bc()
        self.interact()
        return self.finish()

    def pretrain_bc(self) -> None:
        """Phase 1: ``bc_steps`` BC updates on the demos; every ``bc_eval_every`` the BC
        policy is evaluated and the best one kept, stopping after ``bc_patience``
        evaluations without a better one. Then the policy is frozen as the BC policy and a
        checkpoint taken; one after each evaluation before that lets a stopped phase 1
        resume from there (a pixel run's phase 1 can take an hour on a CPU)."""
        cfg, agent, state = self.cfg, self.agent, self.state
        progress = state.get("bc_progress") or {"step": 0, "best": -1.0, "stale": 0}
        best, stale = progress["best"], progress["stale"]
        done = progress["step"]
        bar = tqdm(range(done + 1, cfg.bc_steps + 1), desc="phase 1: BC", total=cfg.bc_steps,
                   initial=done, disable=not self.progress)  # fmt: skip
        for step in bar:
            metrics = agent.bc_update(self.demo_buffer.sample(cfg.batch_size, 1))
            if step % 100 == 0:
                self.logger.log(step, metrics)
                bar.set_postfix(loss=f"{metrics['bc/loss']:.3f}")
            if step % cfg.bc_eval_every == 0 or step == cfg.bc_steps:
                # the policy itself is evaluated: the world model is not trained in phase 1
                result = evaluate(
                    agent, self.eval_envs, cfg.eval_episodes, self.eval_seed, use_bc=True
                )
                self.logger.log(step, scalar_metrics(result, "bc/eval"))
                score = result["success_rate"] + 1e-3 * result["max_stage"]
                if score > best:
                    best, stale = score, 0
                    state["bc_eval"] = result
                    self._bc_best_model = {
                        k: v.detach().clone() for k, v in agent.model.state_dict().items()
                    }
                else:
                    stale += 1
                bar.set_postfix(loss=f"{metrics['bc/loss']:.3f}", success=result["success_rate"])
                if stale >= cfg.bc_patience:
                    break
                if step < cfg.bc_steps:
                    state["bc_progress"] = {"step": step, "best": best, "stale": stale}
                    self.save_checkpoint()
        if self._bc_best_model is not None:
            agent.model.load_state_dict(self._bc_best_model)
        agent.freeze_bc_policy()
        state.pop("bc_progress", None)
        self._bc_best_model = None
        state["phase1_done"], state["bc_best"] = True, best
        self.save_checkpoint()

    def interact(self) -> None:
        """Phase 2: training episodes to the budget, an evaluation every ``eval_every``
        steps and at the end (at an episode's end), a checkpoint every
        ``checkpoint_every`` steps and at the end."""
        cfg, state = self.cfg, self.state
        # stored since evaluations happen at episode ends, past their multiple of eval_every
        next_eval = state.get("next_eval", (state["step"] // cfg.eval_every + 1) * cfg.eval_every)
        self._bar = tqdm(total=cfg.steps, initial=state["step"], desc=f"phase 2: {cfg.mode}",
                         disable=not self.progress)  # fmt: skip
        self.clock = self._run_clock()  # phase 2's speed: phase 1 not counted
        while state["step"] < cfg.steps:
            episode, info = self.collect_episode()
            self._bar.set_postfix(success=info["success"], stage=info["max_stage"])
            if state["step"] >= next_eval or state["step"] >= cfg.steps:
                while next_eval <= state["step"]:  # one evaluation, however long the episode
                    next_eval += cfg.eval_every
                state["next_eval"] = next_eval
                self.record_evaluation(episode)
            due = state["step"] - self._last_checkpoint >= cfg.checkpoint_every
            if due or state["step"] >= cfg.steps:
                self.save_checkpoint()
        self._bar.close()

    def collect_episode(self) -> tuple[dict[str, Any], dict[str, Any]]:
        """One training episode (reset with a seed from the episode count), learning after
        every step; it is saved to ``episodes/``, added to the replay and logged. Returns
        the episode's arrays and its last ``info``."""
        cfg, state = self.cfg, self.state
        start = state["step"]
        obs, info = self.env.reset(seed=cfg.seed * 100_000 + state["episode"])
        episode: dict[str, Any] = {
            "obs": {k: [obs[k]] for k in self.keys},
            "action": [],
            "reward": [],
        }
        done, t = False, 0
        while not done:
            action = self.act(obs, t)
            obs, reward, terminated, truncated, info = self.env.step(action)
            for k in self.keys:
                episode["obs"][k].append(obs[k])
            episode["action"].append(np.asarray(action, np.float32))
            dense = cfg.reward_mode == "dense"
            episode["reward"].append(float(reward) if dense else float(info["stage"]))
            done = terminated or truncated
            state["step"] += 1
            t += 1
            if self._bar is not None:
                self._bar.update(1)
            self.learn()
        finished = {
            "obs": {k: np.stack(v) for k, v in episode["obs"].items()},
            "action": np.stack(episode["action"]),
            "reward": np.asarray(episode["reward"], np.float32),
        }
        EpisodeBuffer.save_episode(self.episodes_dir, state["episode"], finished)
        self.replay.add(finished, negatives=self.lends_negatives(start))
        self.agent.observe(finished["obs"])
        state["episode"] += 1
        outcome = {"success": float(info["success"]), "max_stage": float(info["max_stage"])}
        self.logger.log(state["step"], {f"train/episode_{k}": v for k, v in outcome.items()})
        return finished, info

    def lends_negatives(self, start: int) -> bool:
        """Whether the failing segments of the episode begun at interaction ``start`` are
        discriminator negatives (``disc_negatives``)."""
        return self.cfg.disc_negatives == "all" or start < self.seed_steps

    def planning_probability(self, step: int) -> float:
        """``alpha``: the probability that the planner, not the BC policy, acts at ``step``."""
        return min(1.0, float(self.cfg.alpha0) * step)

    def act(self, obs: dict[str, np.ndarray], t: int) -> np.ndarray:
        """The action at episode step ``t``: while seeding random actions or the frozen BC
        policy's, then the BC policy's with probability ``1 - alpha`` and the planner's
        otherwise; the BC policy's with ``bc_noise``."""
        cfg, agent, step = self.cfg, self.agent, self.state["step"]
        if step < self.seed_steps and cfg.seed_policy == "random":
            return self.env.action_space.sample()
        seeding = step < self.seed_steps
        if agent.bc_model is not None and (
            seeding or self.rng.random() >= self.planning_probability(step)
        ):
            action = agent.act(obs, use_bc=True)
            if cfg.bc_noise:
                noise = self.rng.normal(0.0, cfg.bc_noise, action.shape)
                action = np.clip(action + noise, -1.0, 1.0).astype(np.float32)
            return action
        return agent.act(obs, t0=t == 0)

    def learn(self) -> None:
        """After an env step: once seeding is over, ``utd`` updates per step (owed updates
        carry over), plus ``seed_steps * utd`` at the end of seeding with ``seed_burst``;
        the losses logged every 100 steps."""
        cfg, step = self.cfg, self.state["step"]
        can_sample = len(self.replay) > 0 or (cfg.demo_oversampling and len(self.demo_buffer) > 0)
        if step < self.seed_steps or not can_sample:
            return
        self._updates_owed += cfg.utd
        if step == self.seed_steps and cfg.seed_burst and self.seed_steps:
            # the world model learns the seed data before the planner ever acts
            self._updates_owed += self.seed_steps * cfg.utd
            self._describe(f"phase 2: {cfg.mode} (seed-data burst)")
        while self._updates_owed >= 1:
            self._updates_owed -= 1
            self._metrics = self.update()
        self._describe(f"phase 2: {cfg.mode}")
        if step % 100 == 0 and self._metrics:
            alpha = self.planning_probability(step - 1)  # at the step just taken
            self.logger.log(step, {**self._metrics, "train/alpha": alpha})

    def _describe(self, text: str) -> None:
        if self._bar is not None:
            self._bar.set_description(text)

    def update(self) -> dict[str, float]:
        """One agent update on a batch of :func:`sample_batch` (and, with balanced
        discriminator batches, :func:`~demo3_agent.buffer.sample_stage_states`)."""
        cfg = self.cfg
        batch, num_demo = sample_batch(cfg, self.replay, self.demo_buffer)
        disc_batch = None
        if cfg.learned_reward and cfg.disc_balanced:
            disc_batch = sample_stage_states(
                [b for b in (self.demo_buffer, self.replay) if len(b)],
                cfg.disc_examples_per_class,
                self.num_stages,
                self.disc_rng,
                successors=cfg.disc_bootstrap,
            )
        return self.agent.update(batch, num_demo=num_demo, disc_batch=disc_batch)

    # ---------------------------------------------------------------- evaluation and files
    def record_evaluation(self, latest_episode: dict[str, Any]) -> None:
        """Evaluate the agent at this step (:class:`~demo3_agent.evaluator.Evaluator`: the
        planner, the policy prior, the learned reward's quality and plot on a demo and
        ``latest_episode``), add the point to the curve, log it and rewrite ``results.json``
        (not complete yet)."""
        step = self.state["step"]
        point = self.evaluator(self.agent, step, latest_episode)
        if point.metrics:
            self.logger.log(step, point.metrics)
        self.state["curve"].append(point.result)
        self.logger.log(step, scalar_metrics(point.result, "eval"))
        hours = self.clock.hours_per_100k(step)
        self.state["hours_per_100k"] = hours
        write_results(self.run_dir, self.results(hours))

    def _random_streams(self) -> dict[str, np.random.Generator]:
        return {
            "acting": self.rng,
            "discriminator_batches": self.disc_rng,
            "demo_batches": self.demo_buffer._rng,
            "replay_batches": self.replay._rng,
            "random_actions": self.env.action_space.np_random,
        }

    def random_state(self) -> dict[str, Any]:
        """Where the training's random streams stand (numpy's and torch's), and the updates
        owed: what a resume needs to go on as the run would have."""
        state: dict[str, Any] = {
            "numpy": {k: g.bit_generator.state for k, g in self._random_streams().items()},
            "torch": torch.get_rng_state(),
            "updates_owed": self._updates_owed,
        }
        if torch.cuda.is_available() and self.agent.device.type == "cuda":
            state["cuda"] = torch.cuda.get_rng_state_all()
        return state

    def _restore_random_state(self, state: Mapping[str, Any]) -> None:
        for name, generator in self._random_streams().items():
            generator.bit_generator.state = state["numpy"][name]
        torch.set_rng_state(state["torch"])
        if "cuda" in state and self.agent.device.type == "cuda":
            torch.cuda.set_rng_state_all(state["cuda"])
        self._updates_owed = float(state["updates_owed"])

    def save_checkpoint(self) -> None:
        """Write ``checkpoint.pt`` (agent + loop state) atomically; the one it replaces
        becomes ``checkpoint.prev.pt``.

        A full disk is an ``OSError`` (``ENOSPC``) naming the file and the step, raised
        before anything is written when the checkpoint cannot fit, or when the write fails
        all the same (torch reports that as ``unexpected pos``, naming neither); the earlier
        checkpoints and the episodes stay as they were and no temporary file is left."""
        seconds, steps = self.clock.totals(self.state["step"])
        self.state["phase2_seconds"], self.state["phase2_steps"] = seconds, steps
        what = f"the checkpoint at step {self.state['step']}"
        with training.checkpoint_path(self.checkpoint_file) as tmp:
            # plain values beside the tensors: the file loads with weights_only=True
            ckpt = {"agent": self.agent.state_dict(), "state": plain_state(self.state),
                    "random": self.random_state()}  # fmt: skip
            if self._bc_best_model is not None:  # phase 1 under way
                ckpt["bc_best_model"] = self._bc_best_model
            ensure_free_space(self.checkpoint_file, _tensor_bytes(ckpt), what)
            # a file object: torch's own writer would hide the OSError it meets
            with write_errors(self.checkpoint_file, what), open(tmp, "wb") as f:
                torch.save(ckpt, f)
        self._last_checkpoint = self.state["step"]

    def _load_checkpoint(self, path: Path) -> dict[str, Any]:
        """Load ``path`` into the agent; returns the checkpoint's loop state."""
        return load_checkpoint(self.agent, path)

    def results(self, hours_per_100k: float) -> dict[str, Any]:
        """The ``results.json`` content (:func:`stagegym.training.run_results` + DEMO3's
        own: the mode and the phase-1 BC policy's best evaluation)."""
        cfg, state = self.cfg, self.state
        device = Demo3Agent.describe_device(cfg)
        return {
            **training.run_results(cfg, cfg.mode, state, hours_per_100k, device),
            "mode": cfg.mode,
            "bc_best": state["bc_best"],
            "bc_eval": state.get("bc_eval"),
            "compile_seconds": self.agent.compile_seconds,
            "update_compile_seconds": self.agent.update_compile_seconds,
            "activation_compile_seconds": fused_compile_seconds() if cfg.compile else None,
        }

    def finish(self) -> dict[str, Any]:
        """Write the final ``results.json`` and ``success.png``, close the logs and envs;
        returns the results."""
        cfg, state = self.cfg, self.state
        results = self.results(self.clock.hours_per_100k(state["step"]))
        write_results(self.run_dir, results)
        if state["curve"]:
            plot_success(
                state["curve"],
                self.run_dir / "success.png",
                f"{self.spec.name} ({cfg.mode}, seed {cfg.seed})",
                self.num_stages,
                label="planner",
                start=state.get("bc_eval"),
            )
        self.close()
        return results

    def close_envs(self) -> None:
        """Close the training env and the evaluation envs."""
        for env in (self.env, *self.eval_envs):
            env.close()

    def close(self) -> None:
        """Close the logs and the envs."""
        self.logger.close()
        self.close_envs()
