"""Evaluation episodes and run results, shared by every learner on the suite.

DEMO3 (``demo3_agent``), the SB3 baselines (``stagegym.baselines``) and the benchmark harness
(``stagegym.harness``) all speak the same ``results.json``, so one harness can compare them:

.. code-block:: text

    {"version": 1, "task": "StageGym/<Name>-v0", "method": "demo3", "seed": 1,
     "steps": 5000, "budget": 5000, "complete": true, "hours_per_100k": 3.1,
     "device": "cpu (1 thread)",
     "curve": [{"step": 2500, "success_rate": 0.2, "max_stage": 1.4, "return": 55.0,
                "successes": [0, 1, 0, 0, 0]}, ...],
     "final": <the last curve point or null>, ...}   # learners may add their own keys

``curve`` holds one point per evaluation; ``successes`` is the per-episode outcome behind
``success_rate`` (what a confidence interval over episodes needs). A run is ``complete`` when
it reached its ``budget`` of environment interactions.
"""

from __future__ import annotations

import itertools
import json
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from stagegym.atomic import atomic_path, write_json
from stagegym.episodes import BatchPolicy, EpisodeResult, run_episode, run_episodes_side_by_side
from stagegym.errors import ResultsError
from stagegym.extras import require
from stagegym.video import write_mp4

__all__ = [
    "RESULTS_FILE",
    "RESULTS_VERSION",
    "evaluate_policy",
    "evaluate_side_by_side",
    "interaction_limits",
    "plot_success",
    "read_results",
    "scalar_metrics",
    "write_results",
]

RESULTS_FILE = "results.json"
RESULTS_VERSION = 1
_REQUIRED = ("task", "method", "seed", "steps", "budget", "complete", "curve")
_POINT_KEYS = ("step", "success_rate", "max_stage", "return")

#: ``act(obs, t)``: the action for observation ``obs`` at step ``t`` of the episode
Policy = Callable[[dict[str, np.ndarray], int], np.ndarray]


def evaluate_policy(
    act: Policy,
    env: gym.Env,
    episodes: int,
    seed: int,
    *,
    video_path: str | Path | None = None,
) -> dict[str, Any]:
    """Run ``episodes`` episodes seeded ``seed, seed + 1, ...`` and summarise them.

    Returns ``success_rate``, ``max_stage`` and ``return`` (means over the episodes) and
    ``successes`` (0/1 per episode: :attr:`~stagegym.episodes.EpisodeResult.success`, at the
    episode's end, as the paper counts it). With ``video_path``, the first episode's camera
    frames (stage bar underneath) are written there as an mp4.

    Example:
        >>> import gymnasium as gym, stagegym
        >>> env = gym.make("StageGym/ToyPickPlace-v0", obs_mode="state", cameras=())
        >>> result = evaluate_policy(lambda obs, t: env.action_space.sample(), env, 2, seed=0)
        >>> sorted(result), len(result["successes"])
        (['max_stage', 'return', 'success_rate', 'successes'], 2)
    """
    results = [
        run_episode(
            env,
            _numbering_steps(act),
            seed=seed + episode,
            frames=video_path is not None and episode == 0,
        )
        for episode in range(episodes)
    ]
    return _summary(results, video_path)


def evaluate_side_by_side(
    act: BatchPolicy,
    envs: Sequence[gym.Env],
    episodes: int,
    seed: int,
    *,
    video_path: str | Path | None = None,
    record: list[EpisodeResult] | None = None,
) -> dict[str, Any]:
    """:func:`evaluate_policy` with ``len(envs)`` episodes at a time in lockstep
    (:func:`~stagegym.episodes.run_episodes_side_by_side`): ``act(obs, t)`` answers one
    batch of observations per step, so a planner searches for all of them in one call.
    The same seeds, the same result keys. ``record``: a list that gets the episodes, with
    their observations and the task's progress after each step (to score a learned reward
    on the states the policy reached).

    Example:
        >>> import gymnasium as gym, stagegym
        >>> envs = [gym.make("StageGym/ToyPickPlace-v0", obs_mode="state", cameras=())
        ...         for _ in range(2)]
        >>> zeros = lambda obs, t: np.zeros((len(t), 3), dtype=np.float32)
        >>> evaluate_side_by_side(zeros, envs, 3, seed=0)["successes"]
        [0, 0, 0]
    """
    seeds = [seed + episode for episode in range(episodes)]
    keep = record is not None
    results = run_episodes_side_by_side(
        envs, act, seeds, frames=video_path is not None, observations=keep, progress=keep
    )
    if record is not None:
        record.extend(results)
    return _summary(results, video_path)


def _summary(results: Sequence[EpisodeResult], video_path: str | Path | None) -> dict[str, Any]:
    """The evaluation result of ``results``, the first episode written to ``video_path``."""
    if video_path is not None and results and results[0].frames:
        write_mp4(video_path, results[0].frames)
    successes = [int(r.success) for r in results]
    return {
        "success_rate": float(np.mean(successes)),
        "max_stage": float(np.mean([float(r.max_stage) for r in results])),
        "return": float(np.mean([r.episode_return for r in results])),
        "successes": successes,
    }


def _numbering_steps(act: Policy) -> Callable[[dict[str, np.ndarray]], np.ndarray]:
    """``act`` as an ``obs -> action`` policy for one episode, given the step ``t`` too."""
    steps = itertools.count()
    return lambda obs: act(obs, next(steps))


def scalar_metrics(result: Mapping[str, Any], prefix: str) -> dict[str, float]:
    """The scalar entries of an evaluation result as ``{prefix}/{key}`` log keys.

    Example:
        >>> scalar_metrics({"success_rate": 0.5, "successes": [0, 1], "step": 10}, "eval")
        {'eval/success_rate': 0.5}
    """
    return {
        f"{prefix}/{key}": float(value)
        for key, value in result.items()
        if key != "step" and isinstance(value, (int, float, np.floating, np.integer))
    }


def write_results(run_dir: str | Path, results: Mapping[str, Any]) -> Path:
    """Write ``run_dir/results.json`` atomically (a crash never leaves half a file)."""
    missing = [key for key in _REQUIRED if key not in results]
    if missing:
        raise ResultsError(f"results for {run_dir} lack {missing}")
    return write_json(Path(run_dir) / RESULTS_FILE, {"version": RESULTS_VERSION, **results})


def read_results(path: str | Path) -> dict[str, Any]:
    """Read a ``results.json`` (or the one in a run folder), checking its fields."""
    path = Path(path)
    if path.is_dir():
        path = path / RESULTS_FILE
    try:
        results = json.loads(path.read_text())
    except FileNotFoundError as exc:
        raise ResultsError(f"no {RESULTS_FILE} at {path}") from exc
    except json.JSONDecodeError as exc:
        raise ResultsError(f"{path} is not valid JSON ({exc})") from exc
    if not isinstance(results, dict):
        raise ResultsError(f"{path}: expected a JSON object, got {type(results).__name__}")
    missing = [key for key in _REQUIRED if key not in results]
    if missing:
        raise ResultsError(f"{path} lacks {missing} (written by an older StageGym?)")
    for i, point in enumerate(results["curve"]):
        absent = [key for key in _POINT_KEYS if key not in point]
        if absent:
            raise ResultsError(f"{path}: curve point {i} lacks {absent}")
    return results


def interaction_limits(steps: Sequence[float]) -> tuple[float, float]:
    """The x limits of a plot against interactions: from 0 (where training starts) to 5 %
    past the last step, so one point is drawn where it lies rather than in a window that
    matplotlib would centre on it (a lone point at 2000 got 1900 to 2100).

    Example:
        >>> interaction_limits([2000]), interaction_limits([0, 500, 1000]), interaction_limits([])
        ((-40.0, 2100.0), (-20.0, 1050.0), (-0.02, 1.05))
    """
    right = max([float(s) for s in steps] + [0.0]) or 1.0
    return -0.02 * right, 1.05 * right


def plot_success(
    curve: Sequence[Mapping[str, Any]],
    path: str | Path,
    title: str,
    num_stages: int,
    *,
    label: str = "agent",
    start: Mapping[str, Any] | None = None,
    start_label: str = "phase 1 (BC)",
) -> None:
    """Success rate and mean highest stage vs interactions, side by side, as a png.

    ``start`` is an evaluation drawn at 0 interactions (DEMO3's phase-1 BC policy); points
    with ``pi_success_rate`` (DEMO3's policy prior) get a second, dashed line.
    """
    matplotlib = require("matplotlib", "reward", "plot_success (a trainer's success.png)")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax_stage) = plt.subplots(1, 2, figsize=(9, 3.2))
    steps = [c["step"] for c in curve]
    ax.plot(steps, [c["success_rate"] for c in curve], marker="o", label=label)
    ax_stage.plot(steps, [c["max_stage"] for c in curve], marker="o", label=label)
    if curve and "pi_success_rate" in curve[0]:  # DEMO3's policy prior beside its planner
        prior = [c.get("pi_success_rate", np.nan) for c in curve]
        ax.plot(steps, prior, marker=".", linestyle="--", color="C2", label="policy prior")
        prior_stage = [c.get("pi_max_stage", np.nan) for c in curve]
        ax_stage.plot(steps, prior_stage, marker=".", linestyle="--", color="C2",
                      label="policy prior")  # fmt: skip
    if start is not None:
        ax.plot([0], [start["success_rate"]], "s", color="C1", label=start_label)
        ax_stage.plot([0], [start["max_stage"]], "s", color="C1", label=start_label)
    ax.set_ylim(-0.05, 1.05)
    ax.set_ylabel("success rate")
    ax_stage.set_ylim(-0.1, num_stages + 0.1)
    ax_stage.set_ylabel("highest stage reached (mean)")
    limits = interaction_limits([*steps, 0] if start is not None else steps)
    for a in (ax, ax_stage):
        a.set_xlabel("interactions")
        a.set_xlim(*limits)
        a.legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
