"""A replay buffer that mixes the task's demos into every SAC batch (RLPD's symmetric sampling).

:class:`DemoMixReplayBuffer` is SB3's :class:`~stable_baselines3.common.buffers.DictReplayBuffer`
for the online transitions plus a fixed second ``DictReplayBuffer`` holding the demo
transitions; each :meth:`~DemoMixReplayBuffer.sample` draws ``round(batch_size * demo_ratio)``
rows from the demos and the rest from the online data, with SB3's own sampling, and
concatenates the two samples (Ball et al., 2023, *Efficient Online Reinforcement Learning
with Offline Data*). It is what ``python -m stagegym.baselines.train --demos-in-buffer true``
(the harness's ``sac+demos``) gives SAC as ``replay_buffer_class``.

A demo episode of ``T`` steps (``stagegym.demos`` episodes, or mappings with the same
fields) becomes ``T`` transitions ``(obs[t], actions[t], rewards[t], obs[t+1])``:
``rewards[t]`` is the stage reward earned on reaching ``obs[t+1]``, as the env returns it
online. A step is ``done`` only where the episode *terminated* (``terminations``, all false
for the suite's default 100-step episodes): a time-limit truncation is not a termination, as
with SB3's ``handle_timeout_termination``. Actions are rescaled to ``[-1, 1]`` as SAC
stores its own. With a learned reward, :meth:`~DemoMixReplayBuffer.set_demo_reward` relabels
the demo rewards with it (e.g. the current reward of a
:class:`~stagegym.wrappers.StageRewardLearner`).
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Iterable, Mapping
from typing import Any

import numpy as np
from gymnasium import spaces

from stagegym.extras import missing_extra

try:
    import torch
except ImportError as exc:  # not in the core install
    raise missing_extra("torch", "baselines", __name__, exc) from exc
try:
    from stable_baselines3.common.buffers import DictReplayBuffer
    from stable_baselines3.common.type_aliases import DictReplayBufferSamples
    from stable_baselines3.common.vec_env import VecNormalize
except ImportError as exc:  # pragma: no cover - depends on the install
    raise missing_extra("stable_baselines3", "baselines", __name__, exc) from exc

__all__ = ["DemoMixReplayBuffer", "DemoRewardFn"]

#: ``reward_fn(next_observations, stage_rewards) -> rewards`` for the demo transitions;
#: observations in the env's layout (images HWC), one row per transition
DemoRewardFn = Callable[[dict[str, np.ndarray], np.ndarray], np.ndarray]


def _field(episode: Any, name: str, default: Any = None) -> Any:
    if isinstance(episode, Mapping):
        return episode.get(name, default)
    return getattr(episode, name, default)


class DemoMixReplayBuffer(DictReplayBuffer):
    """SB3's ``DictReplayBuffer`` (the online part) plus a fixed demo store; every batch
    takes ``round(batch_size * demo_ratio)`` rows from the demos, first, then the rest from
    the online data (all of it from the demos while the online part is empty).

    The arguments are ``DictReplayBuffer``'s, plus ``demo_ratio`` (in ``(0, 1)``) and
    ``demos`` (episodes to :meth:`add_demos` at once; SAC builds its buffer itself from
    ``replay_buffer_kwargs``, so ``stagegym.baselines.train`` adds them afterwards, keeping
    them out of the model's saved arguments). ``size()`` counts the online transitions,
    :attr:`demo_size` the demo ones. The demos are pickled with the buffer
    (``model.save_replay_buffer``); a reward function set with :meth:`set_demo_reward` is
    not, so set it again after loading.

    Example:
        >>> import numpy as np
        >>> from types import SimpleNamespace
        >>> from gymnasium import spaces
        >>> obs_space = spaces.Dict({"state": spaces.Box(-5, 5, (3,), np.float32)})
        >>> act_space = spaces.Box(-1, 1, (2,), np.float32)
        >>> demo = SimpleNamespace(  # 4 steps: T+1 observations, T actions and rewards
        ...     observations={"state": np.arange(15, dtype=np.float32).reshape(5, 3)},
        ...     actions=np.ones((4, 2), np.float32), rewards=np.array([0.0, 0.0, 1.0, 2.0]))
        >>> buffer = DemoMixReplayBuffer(100, obs_space, act_space, device="cpu",
        ...                              demo_ratio=0.25)
        >>> buffer.add_demos([demo]), buffer.demo_size, buffer.size()
        (4, 4, 0)
        >>> buffer.sample(8).actions[:, 0].tolist()  # no online data yet: all from demos
        [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
        >>> for _ in range(10):
        ...     buffer.add({"state": np.zeros((1, 3))}, {"state": np.zeros((1, 3))},
        ...                -np.ones((1, 2)), np.zeros(1), np.zeros(1), [{}])
        >>> batch = buffer.sample(8)  # 2 demo rows first, then 6 online rows
        >>> batch.actions[:, 0].tolist(), batch.dones.sum().item()
        ([1.0, 1.0, -1.0, -1.0, -1.0, -1.0, -1.0, -1.0], 0.0)
    """

    demo_buffer: DictReplayBuffer | None
    """The demo transitions (full, one env column), or ``None`` before :meth:`add_demos`."""
    demo_stage_rewards: np.ndarray
    """Each demo transition's recorded reward (the stage reward), kept for relabelling."""
    demo_transposed_keys: set[str]
    """Image keys the demos gave channel last and the buffer stores channel first."""

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Dict,
        action_space: spaces.Space,
        device: torch.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        *,
        demo_ratio: float = 0.5,
        demos: Iterable[Any] | None = None,
    ) -> None:
        super().__init__(
            buffer_size,
            observation_space,
            action_space,
            device=device,
            n_envs=n_envs,
            optimize_memory_usage=optimize_memory_usage,
            handle_timeout_termination=handle_timeout_termination,
        )
        if not 0.0 < float(demo_ratio) < 1.0:
            raise ValueError(f"demo_ratio must be in (0, 1), got {demo_ratio}")
        self.demo_ratio = float(demo_ratio)
        self.demo_buffer = None
        self.demo_stage_rewards = np.zeros(0, np.float32)
        self.demo_transposed_keys: set[str] = set()
        self._demo_reward_fn: DemoRewardFn | None = None
        self._demo_reward_version: Callable[[], Hashable] | None = None
        self._labelled_version: Hashable = None
        if demos is not None:
            self.add_demos(demos)

    # ------------------------------------------------------------------ demos in
    @property
    def demo_size(self) -> int:
        """How many demo transitions the buffer holds."""
        return 0 if self.demo_buffer is None else self.demo_buffer.buffer_size

    def _buffer_layout(self, key: str, value: np.ndarray, where: str) -> np.ndarray:
        """``value`` (``(n, *env shape)``) in the buffer's layout: SB3 stores images channel
        first (``VecTransposeImage``), the demos and the env give them channel last."""
        want = self.obs_shape[key]
        got = value.shape[1:]
        if got == want:
            return value
        if len(got) == 3 and (got[2], got[0], got[1]) == tuple(want):
            self.demo_transposed_keys.add(key)
            return np.transpose(value, (0, 3, 1, 2))
        raise ValueError(
            f"{where}: observation {key!r} has shape {got}, the replay buffer {want}; record "
            "the demos with the env's obs_mode, cameras and image size"
        )

    def _env_layout(self, key: str, value: np.ndarray) -> np.ndarray:
        """The inverse of :meth:`_buffer_layout` for the stored rows of ``key``."""
        if key in self.demo_transposed_keys:
            return np.transpose(value, (0, 2, 3, 1))
        return value

    def _scale_actions(self, actions: np.ndarray) -> np.ndarray:
        """Env actions to the ``[-1, 1]`` actions SAC stores (``policy.scale_action``)."""
        if not isinstance(self.action_space, spaces.Box):
            return actions
        low, high = self.action_space.low, self.action_space.high
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
            return actions
        if np.all(low == -1.0) and np.all(high == 1.0):  # as they are, bit for bit
            return np.clip(actions, -1.0, 1.0)
        return np.clip(2.0 * (actions - low) / (high - low) - 1.0, -1.0, 1.0)

    def add_demos(self, episodes: Iterable[Any]) -> int:
        """Add demo episodes to the demo store (which grows to hold them); returns how many
        transitions were added.

        Each episode has ``observations`` (a dict of ``T + 1``-row arrays; only the keys of
        the buffer's observation space are kept), ``actions`` ``(T, A)``, ``rewards``
        ``(T,)`` and optionally ``terminations`` ``(T,)`` (default: none).
        """
        keys = list(self.observation_space.spaces)
        obs: dict[str, list[np.ndarray]] = {k: [] for k in keys}
        next_obs: dict[str, list[np.ndarray]] = {k: [] for k in keys}
        actions, rewards, dones = [], [], []
        for i, episode in enumerate(episodes):
            where = f"demo episode {i}"
            observations = _field(episode, "observations")
            act = _field(episode, "actions")
            rew = _field(episode, "rewards")
            if observations is None or act is None or rew is None:
                raise TypeError(
                    f"{where}: needs observations, actions and rewards (a stagegym.demos "
                    f"episode or a mapping with those keys); got {type(episode).__name__}"
                )
            act = np.asarray(act, np.float32).reshape(len(act), -1)
            rew = np.asarray(rew, np.float32).reshape(-1)
            steps = len(rew)
            if len(act) != steps:
                raise ValueError(f"{where}: {len(act)} actions for {steps} rewards")
            if act.shape[1:] != (self.action_dim,):
                raise ValueError(
                    f"{where}: actions have {act.shape[1]} dims, the action space {self.action_dim}"
                )
            missing = [k for k in keys if k not in observations]
            if missing:
                raise KeyError(
                    f"{where}: observations lack {missing} (has {sorted(observations)}); "
                    "record the demos with the env's obs_mode and cameras"
                )
            for k in keys:
                value = np.asarray(observations[k])
                if len(value) != steps + 1:
                    raise ValueError(
                        f"{where}: observation {k!r} has {len(value)} rows, expected "
                        f"T+1={steps + 1}"
                    )
                value = self._buffer_layout(k, value, where)
                obs[k].append(value[:-1])
                next_obs[k].append(value[1:])
            terminations = _field(episode, "terminations")
            done = np.zeros(steps, np.float32)
            if terminations is not None:
                done[:] = np.asarray(terminations, bool).reshape(-1)[:steps]
            actions.append(self._scale_actions(act))
            rewards.append(rew)
            dones.append(done)
        added = sum(len(r) for r in rewards)
        if added == 0:
            return 0
        old = self.demo_buffer
        total = self.demo_size + added
        store = DictReplayBuffer(
            total,
            self.observation_space,
            self.action_space,
            device=self.device,
            n_envs=1,
            handle_timeout_termination=True,
        )
        new = slice(self.demo_size, total)
        for k in keys:
            if old is not None:
                store.observations[k][: self.demo_size] = old.observations[k]
                store.next_observations[k][: self.demo_size] = old.next_observations[k]
            store.observations[k][new, 0] = np.concatenate(obs[k])
            store.next_observations[k][new, 0] = np.concatenate(next_obs[k])
        for name, parts in (("actions", actions), ("rewards", rewards), ("dones", dones)):
            if old is not None:
                getattr(store, name)[: self.demo_size] = getattr(old, name)
            getattr(store, name)[new, 0] = np.concatenate(parts)
        if old is not None:
            store.timeouts[: self.demo_size] = old.timeouts  # zeros: demos never time out
        store.pos, store.full = 0, True
        self.demo_buffer = store
        self.demo_stage_rewards = np.concatenate([self.demo_stage_rewards, *rewards])
        self._labelled_version = None
        self._relabel(force=True)
        return added

    def copy_demos_from(self, other: DemoMixReplayBuffer) -> None:
        """Share ``other``'s demo store and demo reward (a resized buffer keeps its demos)."""
        self.demo_buffer = other.demo_buffer
        self.demo_stage_rewards = other.demo_stage_rewards
        self.demo_transposed_keys = set(other.demo_transposed_keys)
        self._demo_reward_fn = other._demo_reward_fn
        self._demo_reward_version = other._demo_reward_version
        self._labelled_version = other._labelled_version

    # ------------------------------------------------------------------ demo reward
    def set_demo_reward(
        self, reward_fn: DemoRewardFn | None, version: Callable[[], Hashable] | None = None
    ) -> None:
        """Label the demo transitions with ``reward_fn(next_obs, stage_rewards)`` instead of
        their recorded stage rewards (``None``: back to those).

        ``version`` (e.g. ``lambda: learner.num_updates``) says when the reward changed: the
        demo rewards are recomputed at the next :meth:`sample` whenever its value differs;
        without it they are computed once, now.
        """
        self._demo_reward_fn = reward_fn
        self._demo_reward_version = version
        self._labelled_version = None
        self._relabel(force=True)

    def _relabel(self, force: bool = False) -> None:
        if self.demo_buffer is None:
            return
        if self._demo_reward_fn is None:
            if force:
                self.demo_buffer.rewards[:, 0] = self.demo_stage_rewards
            return
        version = None if self._demo_reward_version is None else self._demo_reward_version()
        if not force and (self._demo_reward_version is None or version == self._labelled_version):
            return
        store = self.demo_buffer
        next_obs = {k: self._env_layout(k, v[:, 0]) for k, v in store.next_observations.items()}
        rewards = np.asarray(self._demo_reward_fn(next_obs, self.demo_stage_rewards.copy()))
        store.rewards[:, 0] = rewards.reshape(-1).astype(np.float32)
        self._labelled_version = version

    # ------------------------------------------------------------------ sampling
    def sample(self, batch_size: int, env: VecNormalize | None = None) -> DictReplayBufferSamples:
        """One batch: ``round(batch_size * demo_ratio)`` demo rows, then online rows (only
        demo rows while there is no online data, only online ones without demos)."""
        online = self.buffer_size if self.full else self.pos
        if self.demo_buffer is None:
            if online == 0:
                raise ValueError("DemoMixReplayBuffer.sample: no demos and no online data")
            return super().sample(batch_size, env=env)
        self._relabel()
        self.demo_buffer.device = self.device  # SB3's load_replay_buffer sets ours only
        n_demo = batch_size if online == 0 else round(batch_size * self.demo_ratio)
        parts = []
        if n_demo > 0:
            parts.append(self.demo_buffer.sample(n_demo, env=env))
        if batch_size - n_demo > 0:
            parts.append(super().sample(batch_size - n_demo, env=env))
        return _concat(parts)

    # ------------------------------------------------------------------ pickling
    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        # callables (a reward learner, lambdas) stay out of the saved buffer
        state["_demo_reward_fn"] = state["_demo_reward_version"] = None
        state["_labelled_version"] = None
        return state


def _concat(parts: list[DictReplayBufferSamples]) -> DictReplayBufferSamples:
    """The rows of several samples, in order, as one sample (every field of SB3's tuple)."""
    if len(parts) == 1:
        return parts[0]
    fields = {}
    for name in DictReplayBufferSamples._fields:
        values = [getattr(p, name) for p in parts]
        if any(v is None for v in values):
            fields[name] = None
        elif isinstance(values[0], dict):
            fields[name] = {k: torch.cat([v[k] for v in values]) for k in values[0]}
        else:
            fields[name] = torch.cat(values)
    return DictReplayBufferSamples(**fields)
