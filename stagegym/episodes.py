"""One episode of a policy on a StageGym env: the loop that evaluation, ``stagegym rollout``
and demo generation share, and what counts as an episode's success.

**Success** is ``info["success"]`` of the episode's last step: the outcome the episode ends
in. The step contract defines ``success`` per step (the task's success condition holds now)
and ends an episode at the horizon (``truncated``), or at success with
``terminate_on_success=True``, where the last step is the success step; so the episode's
verdict is the last step's. It is what Gymnasium and SB3 tools read from an episode's last
``info`` (``is_success``, which StageGym sets beside ``success``), what TD-MPC2's evaluation
(on which DEMO3's is built) counts, and so what every learner's ``results.json`` reports,
comparably. Having reached success at some step and lost it again (an object knocked off its
target) is not success; it shows as ``max_stage == num_stages`` (``r_t = N`` exactly at
success) in a result, and is what the demo format's ``success`` attribute records.

Example:
    >>> import gymnasium as gym, stagegym
    >>> from stagegym.experts import get_expert
    >>> env = gym.make("StageGym/ToyPickPlace-v0", obs_mode="state", cameras=())
    >>> result = run_episode(env, get_expert("StageGym/ToyPickPlace-v0"), seed=3)
    >>> result.success, result.max_stage, result.length, len(result.stages)
    (True, 2, 100, 101)
    >>> run_episode(env, None, seed=3).length  # uniform random actions
    100
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np

from stagegym.core import is_image_key
from stagegym.video import compose_frame

__all__ = [
    "BatchPolicy",
    "EnvPolicy",
    "EpisodeResult",
    "Policy",
    "StepCallback",
    "run_episode",
    "run_episodes_side_by_side",
]

#: ``policy(obs)``: the action for observation ``obs``
Policy = Callable[[dict[str, np.ndarray]], np.ndarray]
#: ``policy(obs, t)``: one action per row of ``obs`` (observations stacked key by key), ``t``
#: each row's step in its episode (:func:`run_episodes_side_by_side`)
BatchPolicy = Callable[[dict[str, np.ndarray], np.ndarray], np.ndarray]
#: ``on_step(obs, reward, info)``: called after every step with what it returned
StepCallback = Callable[[dict[str, np.ndarray], float, dict[str, Any]], None]


@runtime_checkable
class EnvPolicy(Protocol):
    """A policy that reads the env itself, as the scripted experts
    (:class:`stagegym.experts.Expert`) do: reset after ``env.reset`` and asked for each
    action, both with ``env.unwrapped``."""

    def reset(self, env: Any) -> None:
        """Called right after ``env.reset(seed=...)``."""

    def act(self, env: Any, obs: dict[str, np.ndarray]) -> np.ndarray:
        """The next action."""


@dataclass(frozen=True)
class EpisodeResult:
    """What :func:`run_episode` saw in one episode of ``length`` steps.

    Example:
        >>> result = EpisodeResult(seed=0, success=False, max_stage=2, stages=[0, 1, 2, 1],
        ...                        rewards=[1.0, 2.0, 1.0])
        >>> result.length, result.episode_return  # success reached at step 2, lost at 3
        (3, 4.0)
    """

    #: the seed of ``env.reset(seed=...)``
    seed: int
    #: ``info["success"]`` at the last step (the module docstring says why)
    success: bool
    #: ``info["max_stage"]`` at the last step: the highest stage reward of the episode
    max_stage: int
    #: ``info["stage"]`` after the reset and after each step (``length + 1`` entries)
    stages: list[int]
    #: the reward of each step (``length`` entries)
    rewards: list[float]
    #: with ``frames=True``: :func:`~stagegym.video.compose_frame` of every observation
    #: (``length + 1``; empty when the observations have no camera images)
    frames: list[np.ndarray] | None = None
    #: with ``observations=True``: every observation, the reset's first (``length + 1``)
    observations: list[dict[str, np.ndarray]] | None = None
    #: with ``progress=True``: the task's :meth:`~stagegym.core.StageEnv.stage_progress` after
    #: each step (``length`` entries, ``None`` where the task defines none)
    progress: list[float | None] | None = None

    @property
    def length(self) -> int:
        """The number of steps."""
        return len(self.rewards)

    @property
    def episode_return(self) -> float:
        """The sum of the rewards."""
        return sum(self.rewards)


class _Recording:
    """What an episode loop keeps of one episode as it goes, from the reset on."""

    def __init__(
        self,
        env: gym.Env,
        seed: int,
        obs: dict[str, np.ndarray],
        info: dict[str, Any],
        *,
        frames: bool,
        observations: bool,
        progress: bool = False,
    ) -> None:
        self.seed, self.frames, self.observations = seed, frames, observations
        self.base = env.unwrapped
        self.num_stages = self.base.num_stages
        self.cameras = frames and any(is_image_key(key) for key in obs)
        self.kept_frames = (
            [compose_frame(obs, info["stage"], self.num_stages)] if self.cameras else []
        )
        self.kept_obs = [obs] if observations else []
        self.stages, self.rewards = [int(info["stage"])], []
        self.progress: list[float | None] | None = [] if progress else None

    @property
    def length(self) -> int:
        """The steps so far."""
        return len(self.rewards)

    def add(self, obs: dict[str, np.ndarray], reward: float, info: dict[str, Any]) -> None:
        """One step's outcome."""
        self.stages.append(int(info["stage"]))
        self.rewards.append(float(reward))
        if self.cameras:
            self.kept_frames.append(compose_frame(obs, info["stage"], self.num_stages))
        if self.observations:
            self.kept_obs.append(obs)
        if self.progress is not None:
            self.progress.append(self.base.stage_progress())

    def result(self, info: dict[str, Any]) -> EpisodeResult:
        """The episode, given its last step's ``info``."""
        return EpisodeResult(
            seed=self.seed,
            success=bool(info["success"]),
            max_stage=int(info["max_stage"]),
            stages=self.stages,
            rewards=self.rewards,
            frames=self.kept_frames if self.frames else None,
            observations=self.kept_obs if self.observations else None,
            progress=self.progress,
        )


def run_episode(
    env: gym.Env,
    policy: Policy | EnvPolicy | None,
    *,
    seed: int,
    frames: bool = False,
    observations: bool = False,
    progress: bool = False,
    on_step: StepCallback | None = None,
) -> EpisodeResult:
    """Reset ``env`` with ``seed`` and step it until the episode ends (terminated or
    truncated).

    ``policy`` is a callable ``obs -> action``, an :class:`EnvPolicy` (a scripted expert), or
    ``None`` for uniform random actions from ``env.action_space`` (seed it for repeatable
    ones). ``frames`` keeps a video frame of each observation (stage bar of ``info["stage"]``
    underneath), ``observations`` the observations themselves, ``progress`` the task's
    progress measure after each step; ``on_step`` sees each step (a progress bar, extra
    ``info`` keys).
    """
    obs, info = env.reset(seed=seed)
    base = env.unwrapped
    if isinstance(policy, EnvPolicy):
        policy.reset(base)
    recording = _Recording(env, seed, obs, info, frames=frames, observations=observations,
                           progress=progress)  # fmt: skip
    done = False
    while not done:
        if policy is None:
            action = env.action_space.sample()
        elif isinstance(policy, EnvPolicy):
            action = policy.act(base, obs)
        else:
            action = policy(obs)
        obs, reward, terminated, truncated, info = env.step(action)
        recording.add(obs, float(reward), info)
        if on_step is not None:
            on_step(obs, float(reward), info)
        done = terminated or truncated
    return recording.result(info)


def run_episodes_side_by_side(
    envs: Sequence[gym.Env],
    policy: BatchPolicy,
    seeds: Sequence[int],
    *,
    frames: bool = False,
    observations: bool = False,
    progress: bool = False,
) -> list[EpisodeResult]:
    """The episodes seeded ``seeds``, run ``len(envs)`` at a time in lockstep: one call of
    ``policy`` per step for all of them, as a planner that batches its search wants.

    ``policy(obs, t)`` gets the envs' observations stacked key by key (``(len(envs), ...)``)
    and each env's step in its episode (``0`` at an episode's first step, ``-1`` once the
    env has no episode left, its last observation standing in so that the batch keeps its
    shape), and returns one action per env. An env whose episode ends starts the next
    seed. ``frames`` keeps the frames of the first episode (``seeds[0]``); ``observations``
    and ``progress`` keep every episode's, as :func:`run_episode` does. The results are
    in the order of ``seeds`` and, episode by episode, what :func:`run_episode` returns
    for the same env, seed and actions.

    Example:
        >>> import gymnasium as gym, stagegym
        >>> envs = [gym.make("StageGym/ToyPickPlace-v0", obs_mode="state", cameras=())
        ...         for _ in range(2)]
        >>> zeros = lambda obs, t: np.zeros((len(t), 3), dtype=np.float32)
        >>> results = run_episodes_side_by_side(envs, zeros, seeds=[5, 6, 7])
        >>> [r.seed for r in results], [r.length for r in results]
        ([5, 6, 7], [100, 100, 100])
    """
    if not envs:
        raise ValueError("run_episodes_side_by_side needs at least one env")
    seeds = list(seeds)
    envs = list(envs)[: len(seeds)]
    queue = iter(range(len(seeds)))
    results: list[EpisodeResult | None] = [None] * len(seeds)
    # per env: the index in ``seeds`` and the recording of its running episode, or None
    slots: list[tuple[int, _Recording] | None] = [None] * len(envs)
    last_obs: list[dict[str, np.ndarray]] = [{}] * len(envs)

    def start(j: int) -> None:
        index = next(queue, None)
        if index is None:
            slots[j] = None
            return
        obs, info = envs[j].reset(seed=seeds[index])
        keep = frames and index == 0
        slots[j] = (index, _Recording(envs[j], seeds[index], obs, info, frames=keep,
                                      observations=observations, progress=progress))  # fmt: skip
        last_obs[j] = obs

    for j in range(len(envs)):
        start(j)
    while any(slot is not None for slot in slots):
        batch = {key: np.stack([obs[key] for obs in last_obs]) for key in last_obs[0]}
        t = np.array([-1 if slot is None else slot[1].length for slot in slots])
        actions = np.asarray(policy(batch, t))
        for j, slot in enumerate(slots):
            if slot is None:
                continue
            index, recording = slot
            obs, reward, terminated, truncated, info = envs[j].step(actions[j])
            recording.add(obs, float(reward), info)
            last_obs[j] = obs
            if terminated or truncated:
                results[index] = recording.result(info)
                start(j)
    return [result for result in results if result is not None]
