"""Demonstrations from scripted experts: generation, expert success reports and the shipped set.

- :func:`generate` records an expert's episodes through :class:`RecordDemos` (successful
  ones only by default; episode ``k`` of a run uses seed ``seed + k``, so seeds are distinct
  and the initial states are randomised as the task defines them).
- :func:`evaluate_expert` runs an expert without recording and reports its success rate.
- :func:`ship` regenerates the files in ``stagegym/datasets/`` (compact: actions, simulator
  states and stage rewards, no images) and their manifest entries, then checks that each episode's
  actions replayed from its seed reproduce its stage rewards.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, NamedTuple

import gymnasium as gym

from stagegym.atomic import check_output_file
from stagegym.core import with_task_cameras
from stagegym.demos.format import FORMAT_VERSION
from stagegym.demos.recorder import RecordDemos
from stagegym.episodes import EpisodeResult, run_episode
from stagegym.specs import get_spec

__all__ = [
    "COMPACT_KWARGS",
    "VERIFY_STAGE_TOLERANCE",
    "GenerateResult",
    "ReplayCounts",
    "VerifyResult",
    "evaluate_expert",
    "generate",
    "ship",
    "ship_count",
    "verify_replay",
    "verify_shipped",
]

#: env kwargs of compact recordings: privileged state and no cameras (nothing rendered)
COMPACT_KWARGS: dict[str, Any] = {"obs_mode": "state", "cameras": ()}
#: shipped episodes for tasks outside the paper (the paper's count otherwise)
_DEFAULT_SHIP_COUNT = 10
#: steps a shipped episode's stage may come early or late when replayed with its states
#: restored (:func:`verify_shipped`): drift under the restore threshold moves a humanoid
#: scene's stage by one step on another CPU (HumanoidTransportBox, on an AMD EPYC machine)
VERIFY_STAGE_TOLERANCE = 1


@dataclass
class GenerateResult:
    """One task's generation (or evaluation) run; ``successes`` counts the episodes that
    reached success (successful demos, see :func:`generate`)."""

    task: str
    expert: str
    attempts: int = 0
    successes: int = 0
    kept_seeds: list[int] = field(default_factory=list)
    lengths: list[int] = field(default_factory=list)
    seconds: float = 0.0
    path: Path | None = None

    @property
    def success_rate(self) -> float:
        return self.successes / self.attempts if self.attempts else float("nan")

    @property
    def seconds_per_episode(self) -> float:
        return self.seconds / self.attempts if self.attempts else float("nan")


def ship_count(task: str) -> int:
    """How many episodes ship for ``task``: the paper's count, else 10."""
    return get_spec(task).paper_demos or _DEFAULT_SHIP_COUNT


def _expert_env(task: str, images: bool) -> tuple[Any, dict[str, Any]]:
    from stagegym.experts import get_expert

    expert = get_expert(task)
    if images:
        return expert, with_task_cameras(expert.env_kwargs)
    return expert, {**expert.env_kwargs, **COMPACT_KWARGS}


def _demo_success(episode: EpisodeResult, num_stages: int) -> bool:
    """Whether an expert episode is a successful demo: it reached success at some step
    (``max_stage == N``; the demo format's ``success`` attribute, by which
    :class:`RecordDemos` keeps episodes), even where the expert disturbed the finished task
    before the horizon, so its :attr:`~EpisodeResult.success` (at the end) is False: a demo
    still shows every stage being reached."""
    return episode.max_stage == num_stages


def generate(
    task: str,
    n: int,
    *,
    out: str | os.PathLike[str] | None = None,
    seed: int = 0,
    successful_only: bool = True,
    images: bool = False,
    compact: bool = False,
    max_attempts: int | None = None,
    mode: str = "w",
    progress: bool = True,
) -> GenerateResult:
    """Record ``n`` episodes of ``task``'s expert into ``out`` (default ``<Name>.hdf5`` in the
    current folder: never inside the installed package; :attr:`GenerateResult.path` says
    where it went).

    By default the env runs headless (``obs_mode="state"``, no cameras) and its state
    observations are recorded; ``images=True`` records the task's cameras too;
    ``compact=True`` records no observations at all (actions, rewards, simulator states: the
    shipped form, rendered on ``load``). With ``successful_only`` it tries up to
    ``max_attempts`` seeds (default ``2 n + 10``) and raises ``RuntimeError`` if fewer than
    ``n`` episodes succeed.

    Example:
        >>> import os, tempfile
        >>> from stagegym.demos import load
        >>> out = os.path.join(tempfile.mkdtemp(), "toy.hdf5")
        >>> result = generate("ToyPickPlace", 3, out=out, progress=False)
        >>> result.success_rate, load(out).seeds
        (1.0, [0, 1, 2])
    """
    from tqdm.auto import tqdm

    spec = get_spec(task)
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    if images and compact:
        raise ValueError("images=True and compact=True exclude each other")
    expert, kwargs = _expert_env(spec.id, images)
    path = Path(out) if out is not None else Path(f"{spec.name}.hdf5")
    check_output_file(path)  # before the expert runs, not when its episodes are written
    limit = max_attempts if max_attempts is not None else (2 * n + 10 if successful_only else n)
    result = GenerateResult(task=spec.id, expert=expert.name, path=path)
    env = RecordDemos(
        gym.make(spec.id, **kwargs),
        path,
        successful_only=successful_only,
        source=expert.name,
        env_kwargs=kwargs,
        mode=mode,
        record_observations=not compact,
    )
    bar = tqdm(total=n, desc=f"{spec.name} ({expert.name})", unit="demo", disable=not progress)
    start = time.perf_counter()
    try:
        while env.episodes_kept < n and result.attempts < limit:
            episode_seed = seed + result.attempts
            episode = run_episode(env, expert, seed=episode_seed)
            success = _demo_success(episode, spec.num_stages)
            result.attempts += 1
            result.successes += success
            if success or not successful_only:
                result.kept_seeds.append(episode_seed)
                result.lengths.append(episode.length)
                bar.update(1)
            bar.set_postfix(success=f"{result.successes}/{result.attempts}")
    finally:
        bar.close()
        env.close()  # commits what was recorded, also after Ctrl-C
    result.seconds = time.perf_counter() - start
    if len(result.kept_seeds) < n:
        raise RuntimeError(
            f"{spec.id}: only {len(result.kept_seeds)} of {n} episodes succeeded in "
            f"{result.attempts} attempts ({expert.name}); {path} holds those"
        )
    return result


def evaluate_expert(
    task: str, n: int = 50, *, seed: int = 0, progress: bool = True
) -> GenerateResult:
    """Run ``task``'s expert for ``n`` seeded episodes (compact env, nothing recorded); its
    success rate is that of demo generation: episodes that reached success at some step."""
    from tqdm.auto import tqdm

    spec = get_spec(task)
    expert, kwargs = _expert_env(spec.id, images=False)
    env = gym.make(spec.id, **kwargs)
    result = GenerateResult(task=spec.id, expert=expert.name)
    start = time.perf_counter()
    try:
        for k in tqdm(range(n), desc=f"{spec.name} ({expert.name})", disable=not progress):
            episode = run_episode(env, expert, seed=seed + k)
            result.attempts += 1
            result.successes += _demo_success(episode, spec.num_stages)
            result.lengths.append(episode.length)
    finally:
        env.close()
    result.seconds = time.perf_counter() - start
    return result


class ReplayCounts(NamedTuple):
    """What :func:`verify_replay` found: how many episodes reproduced their stage rewards
    (open loop, or with ``resync`` with the recorded simulator states restored where the
    replay drifted), how many were replayed, how many reproduced open loop, and how many
    of the state-restored ones only within ``stage_tolerance`` steps."""

    reproduced: int
    replayed: int
    open_loop: int
    shifted: int = 0


def verify_replay(
    path: str | os.PathLike[str],
    episodes: int | None = None,
    *,
    progress: bool = False,
    resync: bool = False,
    stage_tolerance: int = 0,
) -> ReplayCounts:
    """Replay the file at ``path`` (all its episodes, or the first ``episodes``) from each
    episode's seed and count those whose stage rewards reproduce: open loop (the actions
    alone), and with ``resync`` an episode that drifts open loop but has recorded states is
    replayed again restoring them where it drifts (the replay :func:`load` renders with);
    that one counts when its stages come at most ``stage_tolerance`` steps early or late
    (:func:`~stagegym.demos.replay.stage_shift`). Open-loop replay is bit-exact only on a
    machine like the recording one: contact-rich scenes (the humanoids) diverge on another
    CPU's floating point. Validates the file against the env it names first."""
    from tqdm.auto import tqdm

    from stagegym.demos.dataset import DemoDataset
    from stagegym.demos.replay import replay_in_file

    with DemoDataset(path) as ds:
        env = ds.make_env()
        count = len(ds) if episodes is None else min(episodes, len(ds))
        open_loop = good = shifted = 0
        try:
            ds.validate(env)
            for i in tqdm(range(count), desc=f"replay {Path(path).name}", disable=not progress):
                episode = ds[i]
                if replay_in_file(env, episode, path, mode="actions").rewards_match:
                    open_loop += 1
                    good += 1
                elif resync and episode.states is not None:
                    shift = replay_in_file(env, episode, path, mode="states").stage_shift
                    good += shift <= stage_tolerance
                    shifted += 0 < shift <= stage_tolerance
        finally:
            env.close()
        return ReplayCounts(good, count, open_loop, shifted)


@dataclass
class VerifyResult:
    """What :func:`verify_shipped` found for one task's shipped demos."""

    task: str
    episodes: int
    required: int
    successful: int
    replayed: int
    reproduced: int
    seconds: float
    open_loop: int = 0
    """Of the reproduced episodes, those that did so open loop (no state restored)."""
    shifted: int = 0
    """Of the reproduced episodes, those whose stages came a step early or late with the
    states restored (:data:`VERIFY_STAGE_TOLERANCE`)."""

    @property
    def ok(self) -> bool:
        return (
            self.successful >= self.required
            and self.successful == self.episodes
            and self.reproduced == self.replayed
        )


def verify_shipped(
    task: str, episodes: int | None = None, *, progress: bool = False
) -> VerifyResult:
    """Check ``task``'s shipped demos the way a user meets them: ``load(task)`` opens the
    file named by the manifest (hash checked), every episode ends successful, there are at
    least the paper's count, the file validates against ``gym.make(task)`` (compact
    observations) and each episode's actions, replayed from its seed, reproduce its stage
    rewards (all episodes, or the first ``episodes``): open loop, or where that drifts on
    this machine, with the recorded simulator states restored (``open_loop`` counts the
    former)."""
    from stagegym.demos.loading import load

    spec = get_spec(task)
    start = time.perf_counter()
    with load(spec.id, render=False) as ds:
        # the recorded flag and the recorded rewards must agree that the episode succeeded
        successful = sum(ep.success and ep.rewards.max() >= ds.num_stages for ep in ds)
        total = len(ds)
        path = ds.path
    counts = verify_replay(
        path, episodes, progress=progress, resync=True, stage_tolerance=VERIFY_STAGE_TOLERANCE
    )
    return VerifyResult(
        task=spec.id,
        episodes=total,
        required=ship_count(spec.id),
        successful=successful,
        replayed=counts.replayed,
        reproduced=counts.reproduced,
        seconds=time.perf_counter() - start,
        open_loop=counts.open_loop,
        shifted=counts.shifted,
    )


def ship(
    tasks: list[str] | None = None,
    *,
    seed: int = 0,
    progress: bool = True,
) -> list[GenerateResult]:
    """Regenerate the shipped demo files of ``tasks`` (default: every task in the manifest)
    at :func:`ship_count` episodes each, and update ``stagegym/datasets/manifest.json``."""
    from stagegym.demos.manifest import (
        datasets_dir,
        read_manifest,
        sha256_of,
        write_manifest_entry,
    )

    folder = datasets_dir()
    if tasks is None:
        tasks = list(read_manifest(folder)["datasets"])
    results = []
    for task in tasks:
        spec = get_spec(task)
        count = ship_count(spec.id)
        path = folder / f"{spec.name}.hdf5"
        result = generate(spec.id, count, out=path, seed=seed, compact=True, progress=progress)
        # where it is made, a file must replay open loop (``resync`` off)
        good, total = verify_replay(path)[:2]
        if good != total:
            raise RuntimeError(
                f"{path}: only {good} of {total} episodes reproduce their stage rewards when "
                "their actions are replayed from the seed; not shipping a non-replayable file"
            )
        _, kwargs = _expert_env(spec.id, images=False)
        write_manifest_entry(
            spec.id,
            {
                "file": path.name,
                "count": count,
                "expert": result.expert,
                "seed": seed,
                "seeds": result.kept_seeds,
                "attempts": result.attempts,
                "expert_success_rate": round(result.success_rate, 4),
                "replay_reproduces": f"{good}/{total}",
                "env_kwargs": {
                    k: list(v) if isinstance(v, tuple) else v for k, v in kwargs.items()
                },
                "format_version": FORMAT_VERSION,
                "bytes": path.stat().st_size,
                "sha256": sha256_of(path),
                "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                "command": f"stagegym demos ship {spec.name}",
            },
            folder,
        )
        result.path = path
        results.append(result)
    return results
