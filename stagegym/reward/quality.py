"""How well a learned stage reward tracks progress, measured offline on held-out rollouts.

A learned term ``tanh(delta_k(z))`` is only worth adding to the stage reward if it rises as a
trajectory gets closer to stage ``k + 1``. This module measures that without an RL run:

1. :func:`heldout_rollouts` rolls out the task's scripted expert, and the expert with a
   uniformly random action at each step with probability ``p`` (:data:`NOISE_RATES`), on seeds
   from :data:`HELDOUT_SEED` on, which no trainer, evaluation or demo generator uses, in an
   env made with ``reward_mode="dense"``: each step then carries the simulator's own shaped
   reward beside the stage.
2. A *scorer* gives each reached state a score (the learned term of a DEMO3 run, of a
   saved wrapper learner, of fresh untrained discriminators, the task's own progress measure
   :meth:`~stagegym.core.StageEnv.stage_progress`, or the dense reward itself).
3. :func:`reward_quality` compares, per stage ``k < N`` on the states reached at stage ``k``:

   - ``pooled_rho``: Spearman of score and dense reward over all those states;
   - ``within_rho``: the same inside each episode's stage-``k`` states with the time step
     partialled out, averaged over episodes: what a term that only recognises the episode
     (its block and goal) or only counts time cannot fake;
   - ``ttn_rho``: Spearman of score and minus the steps left to stage ``k + 1``, on the
     states of episodes that reach it;
   - ``dstep_rho``: Spearman of the step-to-step changes of score and dense reward (what
     shapes a TD target);
   - ``auc``: the AUC of the segment's mean score for "this episode's stage-``k`` segment
     goes on to pass stage ``k``" (what the discriminators' labels ask).

``stagegym reward quality TASK`` prints the table (:mod:`stagegym.reward.cli`); the DEMO3
trainer logs the same figures as ``reward/quality/...`` at every evaluation. The expert's
states are not the ones a learner's planner reaches: :func:`policy_rollouts` rolls out any
policy (seeds from :data:`PLANNER_SEED` on) for the same figures on its own states
(``stagegym reward quality TASK --run RUN --planner-episodes N``), and the trainer scores
its planner's evaluation episodes, which ran on the stage reward, against the task's
progress (``reference="progress"``) as ``reward/planner_quality/...``.

Example:
    >>> eps = heldout_rollouts("ToyPickPlace", episodes=2, rates=(0.0, 0.6), progress=False)
    >>> len(eps), sorted(eps[0].obs)
    (4, ['proprio', 'state'])
    >>> ceiling = reward_quality([e.dense for e in eps], eps, num_stages=2)
    >>> round(ceiling["stages"][0]["pooled_rho"], 2)
    1.0
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from stagegym.extras import missing_extra

try:
    from scipy.stats import rankdata, spearmanr
except ImportError as exc:  # not in the core install
    raise missing_extra("scipy", "reward", __name__, exc) from exc

from stagegym.episodes import EpisodeResult, run_episode
from stagegym.reward.stages import steps_to_next_stage

__all__ = [
    "HELDOUT_SEED",
    "METRICS",
    "NOISE_RATES",
    "PLANNER_SEED",
    "HeldoutEpisode",
    "Scorer",
    "flat_metrics",
    "format_quality",
    "heldout_rollouts",
    "partial_spearman",
    "policy_rollouts",
    "reward_quality",
    "score_episodes",
    "segment_auc",
]

#: random-action rates of the held-out rollouts (0: the expert itself)
NOISE_RATES: tuple[float, ...] = (0.0, 0.3, 0.6, 0.9)
#: first seed of the held-out rollouts; rate ``p``'s episodes start at
#: ``HELDOUT_SEED + 1000 * round(10 * p)``
HELDOUT_SEED = 7_000_000
#: first seed of :func:`policy_rollouts` (a learner's own episodes), disjoint from the above
PLANNER_SEED = 8_000_000
#: the per-stage figures of :func:`reward_quality`, in table order
METRICS: tuple[str, ...] = ("pooled_rho", "within_rho", "ttn_rho", "dstep_rho", "auc")
#: fewest states of a stage for its pooled figure, and inside one episode for its
#: within-episode ones
_MIN_STATES = 8

Scorer = Callable[[Mapping[str, np.ndarray], np.ndarray], np.ndarray]
"""Scores ``(T,)`` for one episode's observations (``(T, ...)`` per key) and stages ``(T,)``."""


@dataclass
class HeldoutEpisode:
    """One held-out rollout: the observation *after* each step, with its stage and the
    simulator's dense reward of that step."""

    obs: dict[str, np.ndarray]
    """Observation key -> ``(T, ...)``: row ``t`` is the observation after step ``t``."""
    stage: np.ndarray
    """``(T,)`` stage rewards (``info["stage"]``) of those observations."""
    dense: np.ndarray | None
    """``(T,)`` the simulator's dense reward of each step (``reward_mode="dense"``), or
    ``None`` for an episode rolled out on another reward (an agent's evaluation episodes)."""
    noise: float
    """The random-action rate it was rolled out with."""
    seed: int
    """Its reset seed."""
    success: bool
    """Whether it reached success."""
    progress: np.ndarray | None = None
    """``(T,)`` the task's own progress measure of those states
    (:meth:`~stagegym.core.StageEnv.stage_progress`), or ``None`` where it defines none."""

    @classmethod
    def from_result(cls, result: EpisodeResult, noise: float = 0.0) -> HeldoutEpisode:
        """The episode of ``result``, recorded with ``observations=True`` (and
        ``progress=True`` for :attr:`progress`), without :attr:`dense`: the result's rewards
        are whatever its env's ``reward_mode`` gave."""
        if result.observations is None:
            raise ValueError("HeldoutEpisode.from_result needs a result with observations")
        rows = result.observations[1:]
        progress = result.progress
        return cls(
            obs={k: np.stack([r[k] for r in rows]) for k in rows[0]},
            stage=np.asarray(result.stages[1:], np.int64),
            dense=None,
            noise=noise,
            seed=result.seed,
            success=bool(result.success),
            progress=None if progress is None or None in progress
            else np.asarray(progress, np.float64),
        )  # fmt: skip


def heldout_rollouts(
    task: str,
    *,
    episodes: int = 15,
    rates: Sequence[float] = NOISE_RATES,
    env_kwargs: Mapping[str, Any] | None = None,
    seed: int = HELDOUT_SEED,
    progress: bool = True,
) -> list[HeldoutEpisode]:
    """``episodes`` rollouts per random-action rate of ``task``'s scripted expert.

    ``env_kwargs`` go to ``gym.make`` (default: the expert's own kwargs in ``obs_mode="state"``
    without cameras, the fast setting); ``reward_mode`` is always ``"dense"``. The random
    actions are drawn from a generator seeded with the episode's seed, so each episode is
    fixed by its seed alone.
    """
    import gymnasium as gym
    from tqdm.auto import tqdm

    from stagegym.reward.cli import _Driven, _noisy, expert_policy, plot_env_kwargs
    from stagegym.specs import get_spec

    spec = get_spec(task)
    expert, act = expert_policy(spec.id)
    kwargs = plot_env_kwargs(expert.env_kwargs, "state") if env_kwargs is None else env_kwargs
    env = gym.make(spec.id, **{**kwargs, "reward_mode": "dense"})
    out: list[HeldoutEpisode] = []
    bar = tqdm(total=episodes * len(rates), desc=f"held-out {spec.name}", disable=not progress)
    try:
        for rate in rates:
            for i in range(episodes):
                ep_seed = seed + 1000 * round(10 * rate) + i
                rng = np.random.default_rng(ep_seed)
                policy = act if rate == 0 else _noisy(act, rate, rng, env.action_space)
                out.append(_rollout(env, _Driven(expert, policy), ep_seed, float(rate)))
                bar.update()
    finally:
        bar.close()
        env.close()
    return out


def policy_rollouts(
    env: Any, policy: Any, *, episodes: int = 10, seed: int = PLANNER_SEED
) -> list[HeldoutEpisode]:
    """``episodes`` rollouts of ``policy`` (an :class:`~stagegym.episodes.EnvPolicy`, as the
    scripted experts are: reset at each episode's start, then asked for each action) in
    ``env``, made with ``reward_mode="dense"``, on seeds from ``seed`` on: the states a
    learner's own policy reaches, to score a learned term on where that learner goes.

    Example:
        >>> import gymnasium as gym
        >>> from stagegym.experts import get_expert
        >>> env = gym.make("StageGym/ToyPickPlace-v0", obs_mode="state", cameras=(),
        ...                reward_mode="dense")
        >>> eps = policy_rollouts(env, get_expert("ToyPickPlace"), episodes=2)
        >>> [e.seed for e in eps], all(e.success for e in eps)
        ([8000000, 8000001], True)
    """
    return [_rollout(env, policy, seed + i, 0.0) for i in range(episodes)]


def _rollout(env: Any, policy: Any, seed: int, noise: float) -> HeldoutEpisode:
    """One episode in ``env`` (made with ``reward_mode="dense"``), its rewards the dense ones."""
    result = run_episode(env, policy, seed=seed, observations=True, progress=True)
    episode = HeldoutEpisode.from_result(result, noise)
    episode.dense = np.asarray(result.rewards, np.float64)
    return episode


def score_episodes(scorer: Scorer, episodes: Sequence[HeldoutEpisode]) -> list[np.ndarray]:
    """``scorer`` applied to each episode: one ``(T,)`` float array per episode."""
    return [np.asarray(scorer(e.obs, e.stage), np.float64).reshape(-1) for e in episodes]


def partial_spearman(x: np.ndarray, y: np.ndarray, t: np.ndarray) -> float:
    """Spearman correlation of ``x`` and ``y`` with ``t`` partialled out: the Pearson
    correlation of their ranks' residuals after a linear fit on ``t``'s ranks (NaN where a
    residual is constant).

    Example:
        >>> t = np.arange(10.0)
        >>> x = np.array([3.0, 1, 4, 1, 5, 9, 2, 6, 5, 3])
        >>> partial_spearman(x, x, t), partial_spearman(x, -x, t)
        (1.0, -1.0)
        >>> bool(np.isnan(partial_spearman(t, t**2, t)))  # both are time itself
        True
    """
    rx, ry, rt = (rankdata(np.asarray(v, np.float64)) for v in (x, y, t))
    design = np.stack([rt, np.ones_like(rt)], 1)
    ex = rx - design @ np.linalg.lstsq(design, rx, rcond=None)[0]
    ey = ry - design @ np.linalg.lstsq(design, ry, rcond=None)[0]
    if ex.std() < 1e-9 or ey.std() < 1e-9:
        return math.nan
    return float(np.corrcoef(ex, ey)[0, 1])


def segment_auc(scores: np.ndarray, labels: np.ndarray) -> float:
    """AUC of ``scores`` for the boolean ``labels`` (ties count half; NaN with one class).

    Example:
        >>> segment_auc(np.array([0.1, 0.4, 0.35, 0.8]), np.array([0, 0, 1, 1]))
        0.75
    """
    scores, labels = np.asarray(scores, np.float64), np.asarray(labels, bool)
    n_pos, n_neg = int(labels.sum()), int((~labels).sum())
    if n_pos == 0 or n_neg == 0:
        return math.nan
    ranks = rankdata(scores)
    return float((ranks[labels].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


def _spearman(x: np.ndarray, y: np.ndarray) -> float:
    if len(x) < 3 or np.std(x) < 1e-12 or np.std(y) < 1e-12:
        return math.nan
    return float(spearmanr(x, y).statistic)


def _mean(values: list[float]) -> float:
    finite = [v for v in values if not math.isnan(v)]
    return float(np.mean(finite)) if finite else math.nan


def reward_quality(
    scores: Sequence[np.ndarray],
    episodes: Sequence[HeldoutEpisode],
    num_stages: int,
    reference: str = "dense",
) -> dict[str, Any]:
    """The per-stage figures (module docstring) of ``scores`` (one array per episode),
    ranked against the episodes' ``reference``: ``"dense"``, the simulator's dense reward,
    or ``"progress"``, the task's own progress measure (for episodes recorded on another
    reward, e.g. an agent's evaluation episodes).

    Returns ``{"stages": [{"stage": k, "states": n, "segments": m, "pooled_rho": ..., ...}
    for k < N], "pooled_rho": mean over stages, "auc": mean over stages, "episodes": E,
    "successes": S}``; a figure without enough data is NaN.
    """
    if len(scores) != len(episodes):
        raise ValueError(f"{len(scores)} score arrays for {len(episodes)} episodes")
    if reference not in ("dense", "progress"):
        raise ValueError(f"reference must be 'dense' or 'progress', got {reference!r}")
    refs = [getattr(e, reference) for e in episodes]
    if any(r is None for r in refs):
        raise ValueError(f"an episode has no {reference} to rank the scores against")
    stages = []
    for k in range(int(num_stages)):
        pool_s, pool_d = [], []
        within, ttn, dstep, seg_score, seg_pass = [], [], [], [], []
        for s, e, ref in zip(scores, episodes, refs, strict=True):
            if s.shape != e.stage.shape:
                raise ValueError(f"scores {s.shape} do not match the episode's {e.stage.shape}")
            at = e.stage == k
            if not at.any():
                continue
            sk, dk = s[at], ref[at]
            pool_s.append(sk)
            pool_d.append(dk)
            if at.sum() >= _MIN_STATES:
                within.append(partial_spearman(sk, dk, np.flatnonzero(at)))
            to_next = steps_to_next_stage(e.stage)[at]
            passing = to_next < len(e.stage)
            if passing.sum() >= _MIN_STATES:
                ttn.append(_spearman(sk[passing], -to_next[passing]))
            both = np.flatnonzero(at[1:] & at[:-1])  # consecutive steps, both at stage k
            if len(both) >= _MIN_STATES:
                dstep.append(_spearman(np.diff(s)[both], np.diff(ref)[both]))
            seg_score.append(float(sk.mean()))
            seg_pass.append(bool(passing.any()))
        all_s = np.concatenate(pool_s) if pool_s else np.zeros(0)
        all_d = np.concatenate(pool_d) if pool_d else np.zeros(0)
        stages.append({
            "stage": k,
            "states": len(all_s),
            "segments": len(seg_pass),
            "pooled_rho": _spearman(all_s, all_d) if len(all_s) >= _MIN_STATES else math.nan,
            "within_rho": _mean(within),
            "ttn_rho": _mean(ttn),
            "dstep_rho": _mean(dstep),
            "auc": segment_auc(np.array(seg_score), np.array(seg_pass)),
        })  # fmt: skip
    return {
        "stages": stages,
        "pooled_rho": _mean([s["pooled_rho"] for s in stages]),
        "auc": _mean([s["auc"] for s in stages]),
        "episodes": len(episodes),
        "successes": int(sum(e.success for e in episodes)),
    }


def flat_metrics(quality: Mapping[str, Any], prefix: str = "reward/quality") -> dict[str, float]:
    """``quality`` as flat log keys: ``{prefix}/stage{k}/{metric}`` (with the stage's
    ``states`` and ``segments``, what each figure rests on) and the two means.

    Example:
        >>> q = {"stages": [{"stage": 0, "states": 40, "pooled_rho": 0.5, "auc": 0.9}],
        ...      "pooled_rho": 0.5, "auc": 0.9}
        >>> flat_metrics(q)
        {'reward/quality/stage0/states': 40.0, 'reward/quality/stage0/pooled_rho': 0.5, 'reward/quality/stage0/auc': 0.9, 'reward/quality/pooled_rho': 0.5, 'reward/quality/auc': 0.9}
    """  # noqa: E501
    out = {}
    for row in quality["stages"]:
        for metric in ("states", "segments", *METRICS):
            if metric in row:
                out[f"{prefix}/stage{row['stage']}/{metric}"] = float(row[metric])
    out[f"{prefix}/pooled_rho"] = float(quality["pooled_rho"])
    out[f"{prefix}/auc"] = float(quality["auc"])
    return out


def format_quality(rows: Mapping[str, Mapping[str, Any]]) -> str:
    """A plain-text table: one line per scorer (``rows``: name -> :func:`reward_quality`)
    and stage, one column per metric.

    Example:
        >>> q = {"stages": [{"stage": 0, "states": 9, "segments": 2, "pooled_rho": 0.5,
        ...      "within_rho": 0.1, "ttn_rho": 0.2, "dstep_rho": float("nan"), "auc": 1.0}]}
        >>> print(format_quality({"fitted": q}))
        scorer  stage  states  pooled_rho  within_rho  ttn_rho  dstep_rho    auc
        fitted      0       9       +0.50       +0.10    +0.20          -  +1.00
    """
    name_w = max([6, *map(len, rows)])
    head = f"{'scorer':<{name_w}}  stage  states" + "".join(
        f"  {m:>{max(len(m), 5)}}" for m in METRICS
    )
    lines = [head]
    for name, quality in rows.items():
        for row in quality["stages"]:
            cells = "".join(f"  {_cell(row.get(m, math.nan)):>{max(len(m), 5)}}" for m in METRICS)
            lines.append(f"{name:<{name_w}}  {row['stage']:>5}  {row['states']:>6}{cells}")
    return "\n".join(lines)


def _cell(value: float) -> str:
    return "-" if value is None or math.isnan(value) else f"{value:+.2f}"
