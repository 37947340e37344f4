"""A learned dense stage reward for any StageGym env and any learner (SB3 included).

:class:`DiscriminatorRewardWrapper` replaces the sparse stage reward ``r_t`` with DEMO3's
learned dense reward ``r_t + beta * tanh(delta_{r_t}(h(o_t)))`` (:mod:`stagegym.reward`),
learning the encoder ``h`` and the stage discriminators ``delta_k`` online:

1. Every step, the observation after the step is encoded and scored by its own stage's
   discriminator; the wrapper returns the dense reward and puts the sparse one in
   ``info["stage_reward"]`` and the learned term in ``info["learned_reward"]``. Until the
   first update the learned term is exactly 0. With ``shaping="potential"`` the term is a
   potential instead: the step pays ``r_t + gamma * phi(o_{t+1}) - phi(o_t)``, ``phi`` the
   term each state was given (a reset scores the episode's first state), so that no state
   pays per step for being overrated (:func:`~stagegym.reward.potential_shaped_reward`).
2. Each finished episode (terminated, truncated, or cut short by ``reset()``) is labelled
   with its maximum stage labels ``s_t = max_{t' >= t} r_{t'}`` and stored; the demos are
   labelled the same way once, up front.
3. Every ``update_every`` env steps the learner takes ``gradient_steps`` Adam steps on the
   discriminator loss, ``demo_ratio`` of each batch drawn from the demos.

The learning state lives in a :class:`~stagegym.reward.StageRewardLearner` and its settings
in a :class:`~stagegym.reward.RewardConfig` (``config=``, or its fields as keyword
arguments); several wrappers can share one learner (``learner=``), and
:class:`DiscriminatorRewardVectorWrapper` drives one from a vector env. These wrappers are
only the Gymnasium side: they track each env's running episode and feed the learner.

**Vector envs.** For ``gym.make_vec`` wrap the *vector* env:
``DiscriminatorRewardVectorWrapper(gym.make_vec(id, n, vectorization_mode="async"), ...)``.
One learner in the main process scores all sub-envs in one batch and learns from all of
their episodes; it works with ``"sync"`` and ``"async"`` and both the ``NextStep`` (default)
and ``SameStep`` autoreset modes. Passing the single-env wrapper through
``gym.make_vec(..., wrappers=[...])`` would instead give each sub-env its *own* learner
(in ``"async"`` mode each lives in its worker process). SB3's own ``DummyVecEnv`` /
``SubprocVecEnv`` take single envs: use :class:`DiscriminatorRewardWrapper` there (one
learner per env unless, in ``DummyVecEnv``, you pass a shared ``learner=``).

**Determinism.** With ``seed=`` set, the network initialisation and the batch sampling are
seeded (and the global RNGs untouched), so the same env seeds and actions give the same
rewards, bit for bit on CPU. CUDA kernels may not be deterministic.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode

from stagegym.reward.config import RewardConfig
from stagegym.reward.learner import Encoder, StageRewardLearner

__all__ = [
    "DiscriminatorRewardVectorWrapper",
    "DiscriminatorRewardWrapper",
]


class _Episode:
    """The observations and stages of one running episode (post-step observations only)."""

    def __init__(self) -> None:
        self.obs: list[dict[str, np.ndarray]] = []
        self.stages: list[int] = []

    def append(self, obs: Mapping[str, np.ndarray], stage: int, keys: Sequence[str]) -> None:
        # copy: an env may reuse its observation buffers
        self.obs.append({k: np.array(obs[k], copy=True) for k in keys})
        self.stages.append(int(stage))

    def flush(self, learner: StageRewardLearner) -> None:
        if self.stages:
            stacked = {k: np.stack([o[k] for o in self.obs]) for k in learner.keys}
            learner.add_episode(stacked, np.asarray(self.stages))
        self.obs, self.stages = [], []


class _RewardFeed:
    """Scores a batch of post-step observations, one row per env, and feeds the learner each
    env's finished episodes and the count of env steps: the step logic of both wrappers."""

    def __init__(self, learner: StageRewardLearner, num_envs: int) -> None:
        self.learner = learner
        self.episodes = [_Episode() for _ in range(num_envs)]
        self.potential = learner.config.shaping == "potential"
        # with a potential: the learned term each env's current state was given
        self.terms = np.zeros(num_envs)

    def start(
        self, obs: Mapping[str, np.ndarray], stages: np.ndarray, rows: np.ndarray | None = None
    ) -> None:
        """Note the learned terms of the first states of the envs just reset (``rows``, by
        default all): the potentials their first steps leave."""
        if self.potential:
            self.terms[slice(None) if rows is None else rows] = self.learner.reward(obs, stages)[1]

    def flush(self) -> None:
        """Store every running episode (an episode cut short by ``reset()`` still teaches)."""
        for episode in self.episodes:
            episode.flush(self.learner)

    def step(
        self,
        obs: Mapping[str, np.ndarray],
        stages: np.ndarray,
        done: np.ndarray,
        valid: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Dense rewards and learned terms of every row; the ``valid`` rows (real steps, not
        a vector env's autoreset steps) are recorded and counted."""
        dense, learned = self.learner.reward(obs, stages)
        if self.potential:
            # a vector env's autoreset rows score the new episode's first state: its term is
            # the one the next step leaves, as for every other row
            dense = stages + self.learner.config.shaping_discount * learned - self.terms
            self.terms = learned.copy()
        keys = self.learner.keys
        for i in np.flatnonzero(valid):
            self.episodes[i].append({k: obs[k][i] for k in keys}, int(stages[i]), keys)
            if done[i]:
                self.episodes[i].flush(self.learner)
        self.learner.on_env_steps(int(np.count_nonzero(valid)))
        return dense, learned


def _env_config(env: Any) -> dict[str, Any]:
    """The settings a task id's shipped demos must be rendered with to match ``env``."""
    names = ("image_size", "cameras", "obs_mode")
    config = {n: getattr(env, n) for n in names if getattr(env, n, None) is not None}
    task = getattr(env, "task", None)
    if getattr(task, "id", None) is not None:
        config["env_id"] = task.id
    return config


def _check_reward_mode(mode: Any) -> None:
    if mode not in (None, "stages"):
        raise ValueError(
            "DiscriminatorRewardWrapper densifies the stage reward: make the env with "
            f"reward_mode='stages' (got reward_mode={mode!r})"
        )


class _LearnedRewardBase:
    """What both wrappers share: building (or sharing) the learner, its step feed, and
    ``save``/``load``. A subclass reads the env in :meth:`_describe_env`."""

    def __init__(
        self,
        env: gym.Env | gym.vector.VectorEnv,
        demos: Any = None,
        encoder: str | Encoder = "default",
        *,
        config: RewardConfig | None = None,
        learner: StageRewardLearner | None = None,
        **overrides: Any,
    ) -> None:
        super().__init__(env)  # the Gymnasium wrapper class next in the MRO
        observation_space, num_stages, demo_match = self._describe_env(env)
        if learner is None:
            learner = StageRewardLearner(
                observation_space,
                num_stages,
                config,
                demos=demos,
                encoder=encoder,
                demo_match=demo_match,
                **overrides,
            )
        elif learner.num_stages != num_stages:
            raise ValueError(
                f"the shared learner has num_stages={learner.num_stages}, this env {num_stages}"
            )
        self.learner = learner
        num_envs = self.num_envs if isinstance(self, gym.vector.VectorWrapper) else 1
        self._feed = _RewardFeed(learner, num_envs)

    def _describe_env(
        self, env: gym.Env | gym.vector.VectorEnv
    ) -> tuple[spaces.Dict, int, dict[str, Any]]:
        """Check ``env`` and return its observation space (of one env), its stage count and
        the settings its task's demos are rendered with (:func:`_env_config`)."""
        raise NotImplementedError

    def save(self, path: str | os.PathLike, *, buffers: bool = False) -> Path:
        """Save the learner (see :meth:`StageRewardLearner.save`)."""
        return self.learner.save(path, buffers=buffers)

    def load(self, path: str | os.PathLike) -> None:
        """Load a learner saved with :meth:`save`."""
        self.learner.load(path)


class DiscriminatorRewardWrapper(_LearnedRewardBase, gym.Wrapper):
    """Return DEMO3's learned dense stage reward, learning it online (module docstring).

    Args:
        env: a StageGym env (``reward_mode="stages"``, the default).
        demos: a ``stagegym.demos`` DemoDataset, a demo file path, a task id (its default
            demo file), or an iterable of episodes with ``observations`` (dict of ``T+1``-row
            arrays) and ``rewards`` (``T`` stage rewards), as objects or mappings.
        encoder: ``"default"`` (:class:`~stagegym.reward.encoders.StageEncoder`, trained
            with the discriminators) or any ``nn.Module``/callable mapping a dict of batched
            tensors (images ``uint8`` HWC, vectors ``float32``) to ``(batch, features)``;
            a custom one is frozen unless ``train_encoder=True``.
        config: the hyperparameters (:class:`~stagegym.reward.RewardConfig`; default: its
            defaults, the paper's where it prints them).
        learner: share an existing :class:`~stagegym.reward.StageRewardLearner` (the other
            arguments are then unused).
        **overrides: fields of :class:`~stagegym.reward.RewardConfig` replacing the
            config's: ``beta``, ``demo_ratio``, ``update_every``, ``gradient_steps``,
            ``batch_size``, ``lr``, ``hidden_dim``, ``shaping``, ``shaping_discount``,
            ``capacity``, ``train_encoder``, ``device``, ``seed``, ``num_threads``.

    Example:
        >>> import gymnasium as gym, stagegym
        >>> env = DiscriminatorRewardWrapper(
        ...     gym.make("StageGym/ToyPickPlace-v0", obs_mode="state", cameras=()),
        ...     update_every=50, seed=0)
        >>> obs, info = env.reset(seed=0)
        >>> for _ in range(100):
        ...     obs, reward, term, trunc, info = env.step(env.action_space.sample())
        >>> env.learner.num_updates > 0, sorted(k for k in info if "reward" in k)
        (True, ['learned_reward', 'stage_reward'])
    """

    def _describe_env(self, env: gym.Env) -> tuple[spaces.Dict, int, dict[str, Any]]:
        _check_reward_mode(getattr(env.unwrapped, "reward_mode", None))
        num_stages = getattr(env.unwrapped, "num_stages", None)
        if num_stages is None:
            raise TypeError(
                f"DiscriminatorRewardWrapper needs a StageGym env (env.unwrapped.num_stages); "
                f"got {env.unwrapped}"
            )
        return env.observation_space, int(num_stages), _env_config(env.unwrapped)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        self._feed.flush()
        obs, info = self.env.reset(seed=seed, options=options)
        self._feed.start({k: obs[k][None] for k in self.learner.keys},
                         np.array([int(info.get("stage", 0))]))  # fmt: skip
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        stage = int(info["stage"])
        dense, learned = self._feed.step(
            {k: obs[k][None] for k in self.learner.keys},
            np.array([stage]),
            done=np.array([terminated or truncated]),
            valid=np.ones(1, bool),
        )
        info["stage_reward"] = float(reward)
        info["learned_reward"] = float(learned[0])
        return obs, float(dense[0]), terminated, truncated, info


class DiscriminatorRewardVectorWrapper(_LearnedRewardBase, gym.vector.VectorWrapper):
    """The learned dense stage reward for a vector env: one learner for all sub-envs.

    Takes the same arguments as :class:`DiscriminatorRewardWrapper`; ``info`` gets
    ``stage_reward`` and ``learned_reward`` arrays (with Gymnasium's ``_key`` masks).

    Example:
        >>> import gymnasium as gym, stagegym
        >>> venv = gym.make_vec("StageGym/ToyPickPlace-v0", num_envs=2,
        ...                     obs_mode="state", cameras=())
        >>> venv = DiscriminatorRewardVectorWrapper(venv, update_every=50, seed=0)
        >>> obs, info = venv.reset(seed=0)
        >>> for _ in range(101):
        ...     obs, reward, term, trunc, info = venv.step(venv.action_space.sample())
        >>> reward.shape, venv.learner.online.size
        ((2,), 200)
    """

    def _describe_env(self, env: gym.vector.VectorEnv) -> tuple[spaces.Dict, int, dict[str, Any]]:
        _check_reward_mode(env.get_attr("reward_mode")[0])
        num_stages = int(env.get_attr("num_stages")[0])
        self.autoreset_mode = env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        if self.autoreset_mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(
                "DiscriminatorRewardVectorWrapper supports the NextStep and SameStep autoreset "
                f"modes, got {self.autoreset_mode}"
            )
        self._autoreset = np.zeros(self.num_envs, bool)
        demo_match = {
            **{n: env.get_attr(n)[0] for n in ("image_size", "cameras", "obs_mode")},
            "env_id": env.get_attr("task")[0].id,
        }
        return env.single_observation_space, num_stages, demo_match

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        self._feed.flush()
        self._autoreset[:] = False
        obs, info = self.env.reset(seed=seed, options=options)
        stages = np.asarray(info.get("stage", np.zeros(self.num_envs)), dtype=np.int64)
        self._feed.start({k: np.asarray(obs[k]) for k in self.learner.keys}, stages)
        return obs, info

    def step(self, actions: Any) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict]:
        obs, rewards, terminated, truncated, info = self.env.step(actions)
        done = np.logical_or(terminated, truncated)
        keys = self.learner.keys
        stages = np.asarray(info["stage"], dtype=np.int64).copy()
        scored = {k: np.asarray(obs[k]) for k in keys}
        if self.autoreset_mode == AutoresetMode.SAME_STEP and done.any():
            # the returned obs of a finished env is already the next episode's first one
            final = info["final_obs"]
            final_info = info["final_info"]
            scored = {k: v.copy() for k, v in scored.items()}
            for i in np.flatnonzero(done):
                for k in keys:
                    scored[k][i] = final[i][k]
                stages[i] = int(final_info["stage"][i])
        valid = ~self._autoreset  # NextStep: a step right after `done` is only a reset
        dense, learned = self._feed.step(scored, stages, done, valid)
        if self.autoreset_mode == AutoresetMode.SAME_STEP and done.any():
            restarted = np.flatnonzero(done)  # the returned obs: the next episode's first
            first_stages = np.asarray(info["stage"], dtype=np.int64)[restarted]
            self._feed.start({k: np.asarray(obs[k])[restarted] for k in keys}, first_stages,
                             restarted)  # fmt: skip
        out = np.where(valid, dense, rewards).astype(np.float64)
        info = dict(info)
        info["stage_reward"] = np.asarray(rewards, dtype=np.float64)
        info["learned_reward"] = np.where(valid, learned, 0.0)
        info["_stage_reward"] = valid.copy()
        info["_learned_reward"] = valid.copy()
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            self._autoreset = done.copy()
        return obs, out, terminated, truncated, info
