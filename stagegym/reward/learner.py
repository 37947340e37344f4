"""The learning state of DEMO3's learned dense stage reward: :class:`StageRewardLearner`.

The learner owns the encoder ``h``, the stage discriminators ``delta_k``
(:mod:`stagegym.reward.discriminators`), the demo and online sample buffers
(:mod:`stagegym.reward.data`) and the optimiser. It scores batches of observations
(:meth:`StageRewardLearner.reward`), stores finished episodes with their discriminator
targets (:meth:`~StageRewardLearner.add_episode`,
:func:`~stagegym.reward.stages.stage_targets`) and takes Adam steps on the discriminator loss
every ``update_every`` env steps (:meth:`~StageRewardLearner.on_env_steps`).
The Gymnasium wrappers (:mod:`stagegym.wrappers.discriminator`) drive it from envs.

With ``seed=`` set, the network initialisation and the batch sampling are seeded (and the
global RNGs untouched), so the same data gives the same rewards, bit for bit on CPU.
"""

from __future__ import annotations

import contextlib
import copy
import os
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from stagegym.extras import missing_extra

try:
    import torch
except ImportError as exc:  # not in the core install
    raise missing_extra("torch", "reward", __name__, exc) from exc
from torch import nn

from stagegym.atomic import atomic_path
from stagegym.devices import resolve_device
from stagegym.reward.config import ACTIVATIONS, RewardConfig
from stagegym.reward.data import (
    Batch,
    SampleBuffer,
    concat_batches,
    demo_split,
    episode_field,
    load_demos,
    sample_balanced,
)
from stagegym.reward.discriminators import (
    StageDiscriminators,
    bootstrapped_targets,
    dense_reward,
    neighbour_targets,
)
from stagegym.reward.encoders import StageEncoder
from stagegym.reward.stages import stage_targets

__all__ = ["Encoder", "StageRewardLearner"]

_FORMAT_VERSION = 2
#: per-update step of the bootstrapped targets' discriminator copy towards the trained ones
_TARGET_RATE = 0.01

Encoder = nn.Module | Callable[[Mapping[str, torch.Tensor]], torch.Tensor]
"""What ``encoder=`` takes besides ``"default"``: a dict of batched tensors -> features."""


class StageRewardLearner:
    """Encoder, stage discriminators, sample buffers and optimiser of the learned reward.

    Used through :class:`~stagegym.wrappers.DiscriminatorRewardWrapper` /
    :class:`~stagegym.wrappers.DiscriminatorRewardVectorWrapper`; public so that several
    wrappers can share one and tools can call :meth:`reward`, :meth:`add_episode` and
    :meth:`update` directly.

    Args:
        observation_space: the env's ``Dict`` observation space.
        num_stages: ``N``, the number of stages counting success.
        config: the hyperparameters (default: :class:`~stagegym.reward.RewardConfig`'s).
        demos: demo episodes, as ``demos=`` of the wrapper.
        encoder: ``"default"`` (:class:`~stagegym.reward.encoders.StageEncoder`) or an
            ``nn.Module``/callable, as ``encoder=`` of the wrapper.
        demo_match: the env's ``image_size``/``cameras``/``obs_mode``/``env_id``, which a
            task id's demos are rendered with and a demo file is checked against.
        **overrides: fields of :class:`~stagegym.reward.RewardConfig` replacing the
            config's (``beta=``, ``update_every=``, ``seed=``, ...).

    Example:
        >>> import gymnasium as gym, stagegym
        >>> env = gym.make("StageGym/ToyPickPlace-v0", obs_mode="state", cameras=())
        >>> learner = StageRewardLearner(env.observation_space, num_stages=2, seed=0)
        >>> obs, info = env.reset(seed=0)
        >>> batch = {k: v[None] for k, v in obs.items()}
        >>> learner.reward(batch, np.array([0]))   # untrained: the learned term is 0
        (array([0.]), array([0.]))
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        num_stages: int,
        config: RewardConfig | None = None,
        *,
        demos: Any = None,
        encoder: str | Encoder = "default",
        demo_match: Mapping[str, Any] | None = None,
        **overrides: Any,
    ) -> None:
        if not isinstance(observation_space, spaces.Dict):
            raise TypeError(
                "the learned stage reward needs a Dict observation space (a StageGym env), "
                f"got {observation_space}"
            )
        config = RewardConfig.build(config, **overrides)
        self.config = config
        self.observation_space = observation_space
        self.num_stages = int(num_stages)
        self.beta = config.beta
        self.demo_ratio = float(config.demo_ratio)
        self.update_every = int(config.update_every)
        self.gradient_steps = int(config.gradient_steps)
        self.batch_size = int(config.batch_size)
        self.lr = float(config.lr)
        self.device = resolve_device(config.device)
        self.num_threads = config.num_threads
        seed, train_encoder = config.seed, config.train_encoder
        self.seed = int(np.random.SeedSequence().entropy % 2**31) if seed is None else int(seed)
        self._rng = np.random.default_rng(self.seed)

        # Seed the initialisation without touching the caller's global torch RNG.
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.seed)
            if isinstance(encoder, str):
                if encoder != "default":
                    raise ValueError(
                        f"encoder must be 'default', an nn.Module or a callable, got {encoder!r}"
                    )
                self.encoder: Encoder = StageEncoder(observation_space)
                self.keys: tuple[str, ...] = self.encoder.keys
                self.train_encoder = True if train_encoder is None else bool(train_encoder)
            elif callable(encoder):
                self.encoder = encoder
                self.keys = tuple(observation_space.spaces)
                self.train_encoder = bool(train_encoder) and isinstance(encoder, nn.Module)
                if train_encoder and not isinstance(encoder, nn.Module):
                    raise ValueError("train_encoder=True needs the encoder to be an nn.Module")
            else:
                raise TypeError(
                    "encoder must be 'default', an nn.Module or a callable mapping a dict of "
                    f"batched tensors to features; got {type(encoder).__name__}"
                )
            if isinstance(self.encoder, nn.Module):
                self.encoder.to(self.device)
            self.feature_dim = self._probe_feature_dim()
            self.discriminators = StageDiscriminators(
                self.feature_dim,
                self.num_stages,
                hidden_dim=config.hidden_dim,
                activation=getattr(nn, ACTIVATIONS[config.activation]),
                num_layers=config.num_layers,
            ).to(self.device)
        # the slowly updated copy whose estimates the bootstrapped targets read
        self.target_discriminators = (
            copy.deepcopy(self.discriminators).requires_grad_(False) if config.bootstrap else None
        )
        params = list(self.discriminators.parameters())
        if self.train_encoder and isinstance(self.encoder, nn.Module):
            params += [p for p in self.encoder.parameters() if p.requires_grad]
        self.optimizer = torch.optim.Adam(params, lr=self.lr)

        # what the buffers hold per key: the encoder may store images downsampled
        stored = getattr(self.encoder, "stored_shape", lambda key, shape: tuple(shape))
        self._layout = {
            k: (stored(k, observation_space[k].shape), np.dtype(observation_space[k].dtype))
            for k in self.keys
        }
        self._preprocess = getattr(self.encoder, "preprocess", None)
        self.online = SampleBuffer(self._layout, config.capacity)
        self.demos: SampleBuffer | None = None
        self.num_updates = 0
        self.env_steps = 0
        self._since_update = 0
        self.last_stats: dict[str, float] = {}
        if demos is not None:
            self.add_demos(demos, match=demo_match)

    # ------------------------------------------------------------------ data in
    def _check_obs(self, obs: Mapping[str, np.ndarray], n: int, where: str) -> None:
        missing = [k for k in self.keys if k not in obs]
        if missing:
            raise KeyError(
                f"{where}: observations lack keys {missing} that the reward encoder needs "
                f"(has {sorted(obs)}); record them with the same cameras/obs_mode as the env"
            )
        for k in self.keys:
            want = self.observation_space[k].shape
            got = np.shape(obs[k])
            if got[1:] != want or got[0] != n:
                raise ValueError(
                    f"{where}: observation {k!r} has shape {got}, expected ({n}, *{want}); "
                    "demos must match the env's image size and cameras (stagegym.demos can "
                    "regenerate them at another size)"
                )

    def add_episode(
        self, observations: Mapping[str, np.ndarray], stages: np.ndarray, *, demo: bool = False
    ) -> None:
        """Store one trajectory with its discriminator targets (``config.target``).

        ``observations[k]`` has one row per entry of ``stages``: the observation *whose* stage
        that is (the one after each step, not the reset observation).
        """
        stages = np.asarray(stages, dtype=np.int64).ravel()
        if len(stages) == 0:
            return
        if stages.min() < 0 or stages.max() > self.num_stages:
            raise ValueError(
                f"stage rewards must lie in {{0..{self.num_stages}}}, got "
                f"[{stages.min()}, {stages.max()}]"
            )
        where = "demo episode" if demo else "episode"
        self._check_obs(observations, len(stages), where)
        obs = self._prep({k: np.asarray(observations[k]) for k in self.keys})
        targets = stage_targets(stages, self.config.target, self.config.progress_discount)
        if isinstance(self.encoder, StageEncoder):
            self.encoder.update_normalizer(obs)
        if demo:
            need = (0 if self.demos is None else self.demos.size) + len(stages)
            if self.demos is None or need > self.demos.capacity:
                # doubling keeps adding many demo episodes linear in their length
                capacity = max(need, 2 * need - len(stages))
                if self.demos is None:
                    self.demos = SampleBuffer(self._layout, capacity)
                else:
                    self.demos = self.demos.grown(capacity)
            self.demos.add(obs, stages, targets)
        else:
            self.online.add(obs, stages, targets)

    def add_demos(self, demos: Any, *, match: Mapping[str, Any] | None = None) -> int:
        """Store demo episodes (see ``demos=`` of the wrapper); returns how many were added.
        ``match``: the env's ``image_size``/``cameras``/``obs_mode``, used to render the
        shipped demos of a task id like the env."""
        count = 0
        for i, episode in enumerate(load_demos(demos, match, self.num_stages)):
            obs = episode_field(episode, "observations", "obs")
            rewards = np.asarray(episode_field(episode, "rewards"))
            if not np.array_equal(rewards, np.round(rewards)):
                raise ValueError(
                    f"demo episode {i}: rewards are not integer stage rewards (recorded with "
                    "reward_mode='stages'?)"
                )
            lengths = {k: len(obs[k]) for k in self.keys if k in obs}
            bad = {k: n for k, n in lengths.items() if n != len(rewards) + 1}
            if bad:
                raise ValueError(
                    f"demo episode {i}: observations need T+1 rows for T={len(rewards)} "
                    f"rewards, got {bad}"
                )
            # row 0 is the reset observation; the reward of step t belongs to row t+1
            self.add_episode({k: v[1:] for k, v in obs.items()}, rewards, demo=True)
            count += 1
        return count

    # ------------------------------------------------------------------ model
    def _prep(self, obs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        return dict(obs) if self._preprocess is None else self._preprocess(obs)

    def _to_torch(self, obs: Mapping[str, np.ndarray]) -> dict[str, torch.Tensor]:
        return {k: torch.as_tensor(np.asarray(obs[k])).to(self.device) for k in self.keys}

    def _encode(self, obs: dict[str, torch.Tensor], train: bool) -> torch.Tensor:
        if train and self.train_encoder:
            return self.encoder(obs)
        with torch.no_grad():
            return self.encoder(obs)

    def _probe_feature_dim(self) -> int:
        sample = {
            k: np.zeros((1, *self.observation_space[k].shape), self.observation_space[k].dtype)
            for k in self.keys
        }
        was_training = getattr(self.encoder, "training", False)
        if isinstance(self.encoder, nn.Module):
            self.encoder.eval()
        z = self._encode(self._to_torch(sample), train=False)
        if isinstance(self.encoder, nn.Module):
            self.encoder.train(was_training)
        if not isinstance(z, torch.Tensor) or z.ndim != 2 or z.shape[0] != 1:
            raise ValueError(
                "the encoder must map a dict of batched tensors to a (batch, features) tensor; "
                f"for a batch of 1 it returned {getattr(z, 'shape', type(z))}"
            )
        return int(z.shape[1])

    @contextlib.contextmanager
    def _cpu_threads(self) -> Iterator[None]:
        """Run torch ops with ``num_threads`` CPU threads, restoring the caller's setting.

        The nets are small: on a loaded machine (e.g. vector-env workers or a test run beside
        the learner) torch's default thread pool spends its time waiting on busy cores, and
        one thread is much faster there and no slower on an idle machine.
        """
        if self.num_threads is None or self.device.type != "cpu":
            yield
            return
        before = torch.get_num_threads()
        torch.set_num_threads(self.num_threads)
        try:
            yield
        finally:
            torch.set_num_threads(before)

    @property
    def trained(self) -> bool:
        """Whether at least one update has run (before that the learned term is 0)."""
        return self.num_updates > 0

    def logits(self, obs: Mapping[str, np.ndarray], stage: np.ndarray) -> np.ndarray:
        """Each sample's own stage's discriminator logit (batched numpy in and out)."""
        stage_t = torch.as_tensor(np.asarray(stage, dtype=np.int64), device=self.device)
        self.discriminators.eval()
        if self.train_encoder:  # a frozen encoder (maybe an agent's) keeps its own mode
            self.encoder.eval()
        with torch.no_grad(), self._cpu_threads():
            z = self.encoder(self._to_torch(self._prep(obs)))
            out = self.discriminators.logits(z, stage_t)
        return out.double().cpu().numpy()

    def reward(
        self, obs: Mapping[str, np.ndarray], stage: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Dense reward and learned term for a batch of observations and their stages."""
        stage = np.asarray(stage, dtype=np.int64)
        if not self.trained:
            dense = stage.astype(np.float64)
            return dense, np.zeros_like(dense)
        dense = dense_reward(stage, self.logits(obs, stage), self.num_stages, self.beta)
        return dense, dense - stage

    # ------------------------------------------------------------------ learning
    def _sample(self) -> Batch | None:
        if self.config.balanced:
            share = self.demo_ratio if self.online.size else 1.0
            per_class = max(1, self.batch_size // (2 * self.num_stages))
            return sample_balanced([self.demos, self.online], [share, 1.0 - share], per_class,
                                   self.num_stages, self._rng, self.config.bootstrap)  # fmt: skip
        demo_size = 0 if self.demos is None else self.demos.size
        n_demo, n_online = demo_split(self.batch_size, self.demo_ratio, demo_size, self.online.size)
        parts = [
            buffer.sample(self._rng, n, self.config.bootstrap)
            for buffer, n in ((self.demos, n_demo), (self.online, n_online))
            if n > 0 and buffer is not None
        ]
        return concat_batches(parts) if parts else None

    def update(self, gradient_steps: int | None = None) -> dict[str, float]:
        """Take ``gradient_steps`` (default: the configured number) Adam steps on the
        discriminator loss; returns the last step's loss and per-stage accuracy. Does nothing
        (returns ``{}``) while there is no data."""
        steps = self.gradient_steps if gradient_steps is None else int(gradient_steps)
        with self._cpu_threads():
            return self._update(steps)

    def _update(self, steps: int) -> dict[str, float]:
        stats: dict[str, float] = {}
        for _ in range(steps):
            batch = self._sample()
            if batch is None:
                return {}
            obs, stage, target, *following = batch
            self.discriminators.train()
            if self.train_encoder:
                self.encoder.train()
            stage_t = torch.as_tensor(stage.astype(np.int64), device=self.device)
            target_t = torch.as_tensor(target.astype(np.float32), device=self.device)
            if following:
                target_t = self._bootstrapped(stage_t, target_t, *following[0])
            z = self._encode(self._to_torch(obs), train=True)
            lent = neighbour_targets(z, stage_t, target_t, self.config.neighbour_radius)
            loss = self.discriminators.loss(z, stage_t, lent)
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.optimizer.step()
            if self.target_discriminators is not None:
                pairs = zip(self.target_discriminators.parameters(),
                            self.discriminators.parameters(), strict=True)  # fmt: skip
                with torch.no_grad():
                    for slow, fast in pairs:
                        slow.lerp_(fast, _TARGET_RATE)
            self.num_updates += 1
            stats = {"loss": float(loss.detach())}
        if steps and stats:
            stats.update(self._accuracy(z.detach(), stage_t, target_t))
            self.last_stats = stats
        return stats

    def _bootstrapped(
        self,
        stage: torch.Tensor,
        stored: torch.Tensor,
        next_obs: Mapping[str, np.ndarray],
        next_stage: np.ndarray,
        continues: np.ndarray,
    ) -> torch.Tensor:
        """:func:`~stagegym.reward.discriminators.bootstrapped_targets` of a batch, read from
        the slowly updated discriminators on the next states."""
        assert self.target_discriminators is not None
        with torch.no_grad():
            z_next = self._encode(self._to_torch(next_obs), train=False)
            probability = torch.sigmoid(self.target_discriminators.logits(z_next, stage))
        return bootstrapped_targets(
            stage,
            torch.as_tensor(next_stage.astype(np.int64), device=self.device),
            torch.as_tensor(continues, device=self.device),
            stored,
            probability,
            self.config.progress_discount,
        )

    def _accuracy(
        self, z: torch.Tensor, stage: torch.Tensor, target: torch.Tensor
    ) -> dict[str, float]:
        """Per stage, how often ``delta_k > 0`` agrees with ``target > 1/2``."""
        with torch.no_grad():
            pred = self.discriminators.logits(z, stage) > 0
        target = target > 0.5
        out = {}
        for k in range(self.num_stages):
            mask = stage == k
            if bool(mask.any()):
                out[f"accuracy_stage{k}"] = float((pred[mask] == target[mask]).float().mean())
        return out

    def on_env_steps(self, n: int = 1) -> None:
        """Count ``n`` env steps and run an update every ``update_every`` of them."""
        self.env_steps += n
        self._since_update += n
        if self._since_update >= self.update_every:
            self._since_update = 0
            self.update()

    # ------------------------------------------------------------------ persistence
    def _checkpoint_config(self) -> dict[str, Any]:
        return {
            "num_stages": self.num_stages,
            "keys": list(self.keys),
            "feature_dim": self.feature_dim,
            "beta": self.beta,
            "default_encoder": isinstance(self.encoder, StageEncoder),
            "hidden_dim": self.discriminators.hidden_dim,
            "num_layers": self.discriminators.num_layers,
            "activation": self.config.activation,
            "target": self.config.target,
            "progress_discount": self.config.progress_discount,
        }

    def state_dict(self, *, buffers: bool = False) -> dict[str, Any]:
        """Everything needed to resume (weights, optimiser, counters, sampling RNG); with
        ``buffers=True`` also the stored samples (demos and online)."""
        state: dict[str, Any] = {
            "format_version": _FORMAT_VERSION,
            "config": self._checkpoint_config(),
            "discriminators": self.discriminators.state_dict(),
            "target_discriminators": None
            if self.target_discriminators is None
            else self.target_discriminators.state_dict(),
            "encoder": self.encoder.state_dict() if isinstance(self.encoder, nn.Module) else None,
            "optimizer": self.optimizer.state_dict(),
            "num_updates": self.num_updates,
            "env_steps": self.env_steps,
            "since_update": self._since_update,
            "rng": self._rng.bit_generator.state,
        }
        if buffers:
            state["online"] = self.online.state()
            state["demos"] = self.demos.state() if self.demos is not None else None
        return state

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`state_dict`; raises ``ValueError`` naming any mismatch."""
        if state.get("format_version") != _FORMAT_VERSION:
            raise ValueError(
                f"unsupported reward checkpoint format {state.get('format_version')!r} "
                f"(this version reads {_FORMAT_VERSION})"
            )
        mine, theirs = self._checkpoint_config(), dict(state["config"])
        diff = {
            k: (theirs.get(k), v) for k, v in mine.items() if k != "beta" and theirs.get(k) != v
        }
        if diff:
            raise ValueError(
                "reward checkpoint does not fit this learner: "
                + ", ".join(f"{k}: checkpoint {a!r} vs here {b!r}" for k, (a, b) in diff.items())
            )
        optimizer = state["optimizer"]
        self.discriminators.load_state_dict(state["discriminators"])
        if self.target_discriminators is not None:
            slow = state.get("target_discriminators") or state["discriminators"]
            self.target_discriminators.load_state_dict(slow)
        if isinstance(self.encoder, nn.Module) and state["encoder"] is not None:
            self.encoder.load_state_dict(state["encoder"])
        self.optimizer.load_state_dict(optimizer)
        self.num_updates = int(state["num_updates"])
        self.env_steps = int(state["env_steps"])
        self._since_update = int(state["since_update"])
        self._rng.bit_generator.state = state["rng"]
        if state.get("online") is not None:
            self.online.load_state(state["online"])
        if state.get("demos") is not None:
            self.demos = SampleBuffer(self._layout, len(state["demos"]["stage"]))
            self.demos.load_state(state["demos"])

    def save(self, path: str | os.PathLike, *, buffers: bool = False) -> Path:
        """Write :meth:`state_dict` to ``path`` with ``torch.save`` (atomically: a reader
        never sees half a file); returns the path."""
        path = Path(path)
        with atomic_path(path) as tmp:
            torch.save(self.state_dict(buffers=buffers), tmp)
        return path

    def load(self, path: str | os.PathLike) -> None:
        """Restore a file written by :meth:`save` (tensors and plain types only)."""
        state = torch.load(Path(path), map_location=self.device, weights_only=True)
        self.load_state_dict(state)
