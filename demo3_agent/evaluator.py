"""DEMO3's evaluations: :func:`evaluate` runs seeded episodes of the planner, the policy
prior or the BC policy; :class:`Evaluator` is phase 2's evaluation at a step.

Phase 2's evaluation is the planner's and the policy prior's seeded episodes (with a video of
the first), the learned reward's quality on the task's held-out expert rollouts and on the
planner's own evaluation states, and the learned reward plotted on a demo and the latest
training episode. It reads the agent and nothing of the training loop, and draws from its
own random streams: the figures depend on the agent's parameters alone, and the training
goes on as if it had not run.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch

import stagegym
from demo3_agent.agent import Demo3Agent
from demo3_agent.config import Demo3Config
from stagegym import training
from stagegym.episodes import EpisodeResult
from stagegym.evaluation import evaluate_side_by_side
from stagegym.reward.cli import plot_env_kwargs
from stagegym.reward.plot import plot_stage_rewards
from stagegym.reward.quality import (
    HeldoutEpisode,
    flat_metrics,
    heldout_rollouts,
    reward_quality,
    score_episodes,
)

__all__ = ["EvaluationPoint", "Evaluator", "evaluate", "plot_learned_reward"]


def evaluate(
    agent: Demo3Agent,
    envs: gym.Env | Sequence[gym.Env],
    episodes: int,
    seed: int,
    *,
    use_bc: bool = False,
    plan: bool = True,
    video_path: Path | None = None,
    record: list[EpisodeResult] | None = None,
) -> dict[str, Any]:
    """Success rate, max stage and return over ``episodes`` seeded evaluation episodes of
    the planner, the policy prior (``plan=False``) or the frozen BC policy (``use_bc``),
    ``len(envs)`` episodes side by side (one batched search per step). The planner's draws
    come from a stream seeded by ``seed`` and the caller's stream goes on after as if the
    episodes had not been run: how a run evaluates never changes how it trains. ``record``
    gets the episodes (:func:`stagegym.evaluation.evaluate_side_by_side`)."""
    envs = [envs] if isinstance(envs, gym.Env) else list(envs)
    with _own_random_stream(agent.device, seed):
        return evaluate_side_by_side(
            lambda obs, t: agent.act_batch(obs, t, eval_mode=True, use_bc=use_bc, plan=plan),
            envs,
            episodes,
            seed,
            video_path=video_path,
            record=record,
        )


@contextlib.contextmanager
def _own_random_stream(device: torch.device, seed: int) -> Iterator[None]:
    """Torch's draws inside (on the CPU and on ``device``) from a state seeded by ``seed``;
    the states before are restored on the way out."""
    cuda = []
    if device.type == "cuda":
        cuda = [torch.cuda.current_device() if device.index is None else device.index]
    with torch.random.fork_rng(devices=cuda):
        torch.default_generator.manual_seed(seed)
        for index in cuda:
            torch.cuda.default_generators[index].manual_seed(seed)
        yield


@dataclass
class EvaluationPoint:
    """One evaluation: the curve's point (``results.json``, its ``step`` included) and the
    metrics it logs."""

    result: dict[str, Any]
    metrics: dict[str, float] = field(default_factory=dict)


def plot_learned_reward(
    agent: Demo3Agent, episodes: list[dict[str, Any]], path: Path, title: str
) -> None:
    """The stage reward plus the learned term along each of ``episodes`` (buffer episodes
    with a ``label``), as a png."""
    curves = []
    for i, ep in enumerate(episodes):
        obs = {k: v[1:] for k, v in ep["obs"].items()}  # the states each reward was earned in
        label = ep.get("label", f"episode {i}")
        curves.append({"dense": agent.learned_reward(obs, ep["reward"]), "stage": ep["reward"],
                       "label": label})  # fmt: skip
    plot_stage_rewards(curves, path, num_stages=agent.num_stages, beta=agent.cfg.beta,
                       title=title, xlabel="step", ylabel="stage reward + learned term",
                       figsize=(6, 3.2), dpi=110, legend_size=7)  # fmt: skip


class Evaluator:
    """Phase 2's evaluation of an agent of run ``cfg`` on ``envs`` (one per side-by-side
    episode; the caller closes them), writing its video and plot into ``run_dir``; ``demo``
    (a buffer episode) is the demo the learned reward is plotted on."""

    def __init__(
        self,
        cfg: Demo3Config,
        run_dir: Path,
        num_stages: int,
        envs: list[gym.Env],
        demo: dict[str, Any] | None = None,
    ) -> None:
        self.cfg, self.run_dir, self.num_stages, self.envs = cfg, Path(run_dir), num_stages, envs
        self.seed = training.eval_seed(cfg)
        self.spec = stagegym.get_spec(cfg.task)
        self.demo = demo
        self._heldout: list[HeldoutEpisode] | None = None  # the reward-quality rollouts

    def __call__(
        self, agent: Demo3Agent, step: int, latest_episode: dict[str, Any]
    ) -> EvaluationPoint:
        """Evaluate ``agent`` at ``step``: the planner (with a video if ``save_video``), the
        policy prior, and with the learned reward its quality and its plot on the demo and
        ``latest_episode``."""
        cfg = self.cfg
        video = self.run_dir / "videos" / f"eval_{step}.mp4" if cfg.save_video else None
        scoring = bool(cfg.learned_reward and cfg.reward_quality_episodes)
        planned: list[EpisodeResult] = []
        result = evaluate(agent, self.envs, cfg.eval_episodes, self.seed,
                          video_path=video, record=planned if scoring else None)  # fmt: skip
        prior = evaluate(agent, self.envs, cfg.eval_episodes, self.seed, plan=False)
        result.update({f"pi_{k}": v for k, v in prior.items()})
        result["step"] = step
        point = EvaluationPoint(result)
        quality = self.reward_quality(agent) if scoring else None
        if quality is not None:
            point.metrics.update(flat_metrics(quality))
            result["reward_quality"] = {k: quality[k] for k in ("pooled_rho", "auc")}
        on_planned = self.planner_reward_quality(agent, planned)
        if on_planned is not None:
            point.metrics.update(flat_metrics(on_planned, "reward/planner_quality"))
            result["planner_reward_quality"] = {k: on_planned[k] for k in ("pooled_rho", "auc")}
        if cfg.learned_reward and self.demo is not None:
            episodes = [dict(self.demo, label="demo (success)"),
                        dict(latest_episode, label="latest rollout")]  # fmt: skip
            title = f"{self.spec.name}: learned reward after {step} interactions"
            plot_learned_reward(agent, episodes, self.run_dir / f"learned_reward_{step}.png", title)
        return point

    def planner_reward_quality(
        self, agent: Demo3Agent, planned: list[EpisodeResult]
    ) -> dict[str, Any] | None:
        """The learned reward's quality figures on the states of the planner's evaluation
        episodes ``planned``, ranked against the task's own progress measure (the episodes
        ran on the stage reward): the term where the planner acts, not where the expert
        does. ``None`` without episodes or for a task that defines no progress measure."""
        episodes = [HeldoutEpisode.from_result(result) for result in planned]
        if not episodes or any(e.progress is None for e in episodes):
            return None
        scores = score_episodes(agent.learned_term, episodes)
        return reward_quality(scores, episodes, self.num_stages, reference="progress")

    def reward_quality(self, agent: Demo3Agent) -> dict[str, Any] | None:
        """The learned reward's quality figures (:func:`stagegym.reward.quality.reward_quality`)
        on the task's held-out expert rollouts, rolled out once; ``None`` for a task without
        a scripted expert, or with ``reward_quality_episodes=0``."""
        if not self.cfg.reward_quality_episodes:
            return None
        if self._heldout is None:
            from stagegym.experts import get_expert

            try:
                expert = get_expert(self.spec.id)
            except LookupError:
                self._heldout = []
                return None
            # the agent's observations, with the privileged state the expert reads
            kwargs = plot_env_kwargs(expert.env_kwargs, self.cfg.obs, self.cfg.image_size)
            if self.cfg.stages is not None:
                kwargs["stages"] = self.cfg.stages
            self._heldout = heldout_rollouts(
                self.spec.id, episodes=self.cfg.reward_quality_episodes, env_kwargs=kwargs,
                progress=False,
            )  # fmt: skip
        if not self._heldout:
            return None
        scores = score_episodes(agent.learned_term, self._heldout)
        return reward_quality(scores, self._heldout, self.num_stages)
