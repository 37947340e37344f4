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

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np

from stagegym.core import is_image_key
from stagegym.video import compose_frame

__all__ = ["EnvPolicy", "EpisodeResult", "Policy", "StepCallback", "run_episode"]

#: ``policy(obs)``: the action for observation ``obs``
Policy = Callable[[dict[str, np.ndarray]], np.ndarray]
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

    @property
    def length(self) -> int:
        """The number of steps."""
        return len(self.rewards)

    @property
    def episode_return(self) -> float:
        """The sum of the rewards."""
        return sum(self.rewards)


def run_episode(
    env: gym.Env,
    policy: Policy | EnvPolicy | None,
    *,
    seed: int,
    frames: bool = False,
    observations: bool = False,
    on_step: StepCallback | None = None,
) -> EpisodeResult:
    """Reset ``env`` with ``seed`` and step it until the episode ends (terminated or
    truncated).

    ``policy`` is a callable ``obs -> action``, an :class:`EnvPolicy` (a scripted expert), or
    ``None`` for uniform random actions from ``env.action_space`` (seed it for repeatable
    ones). ``frames`` keeps a video frame of each observation (stage bar of ``info["stage"]``
    underneath), ``observations`` the observations themselves; ``on_step`` sees each step
    (a progress bar, extra ``info`` keys).
    """
    obs, info = env.reset(seed=seed)
    base = env.unwrapped
    if isinstance(policy, EnvPolicy):
        policy.reset(base)
    num_stages = base.num_stages
    cameras = frames and any(is_image_key(key) for key in obs)
    kept_frames = [compose_frame(obs, info["stage"], num_stages)] if cameras else []
    kept_obs = [obs] if observations else []
    stages, rewards = [int(info["stage"])], []
    done = False
    while not done:
        if policy is None:
            action = env.action_space.sample()
        elif isinstance(policy, EnvPolicy):
            action = policy.act(base, obs)
        else:
            action = policy(obs)
        obs, reward, terminated, truncated, info = env.step(action)
        stages.append(int(info["stage"]))
        rewards.append(float(reward))
        if cameras:
            kept_frames.append(compose_frame(obs, info["stage"], num_stages))
        if observations:
            kept_obs.append(obs)
        if on_step is not None:
            on_step(obs, float(reward), info)
        done = terminated or truncated
    return EpisodeResult(
        seed=seed,
        success=bool(info["success"]),
        max_stage=int(info["max_stage"]),
        stages=stages,
        rewards=rewards,
        frames=kept_frames if frames else None,
        observations=kept_obs if observations else None,
    )
