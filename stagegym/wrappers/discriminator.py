"""A learned dense stage reward for any StageGym env and any learner (SB3 included).

:class:`DiscriminatorRewardWrapper` replaces the sparse stage reward ``r_t`` with DEMO3's
learned dense reward ``r_t + beta * tanh(delta_{r_t}(h(o_t)))`` (:mod:`stagegym.reward`),
learning the encoder ``h`` and the stage discriminators ``delta_k`` online:

1. Every step, the observation after the step is encoded and scored by its own stage's
   discriminator; the wrapper returns the dense reward and puts the sparse one in
   ``info["stage_reward"]`` and the learned term in ``info["learned_reward"]``. Until the
   first update the learned term is exactly 0.
2. Each finished episode (terminated, truncated, or cut short by ``reset()``) is labelled
   with its maximum stage labels ``s_t = max_{t' >= t} r_{t'}`` and stored; the demos are
   labelled the same way once, up front.
3. Every ``update_every`` env steps the learner takes ``gradient_steps`` Adam steps on the
   discriminator loss, ``demo_ratio`` of each batch drawn from the demos.

The learning state lives in a :class:`StageRewardLearner`, so several wrappers can share one
(``learner=``) and :class:`DiscriminatorRewardVectorWrapper` can drive it from a vector env.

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

import contextlib
import os
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from torch import nn

from stagegym.reward import StageDiscriminators, check_beta, dense_reward, max_stage_labels
from stagegym.wrappers.encoders import StageEncoder

__all__ = [
    "DiscriminatorRewardVectorWrapper",
    "DiscriminatorRewardWrapper",
    "StageRewardLearner",
    "describe_device",
    "resolve_device",
]

_FORMAT_VERSION = 1

Encoder = nn.Module | Callable[[Mapping[str, torch.Tensor]], torch.Tensor]


def resolve_device(device: str | torch.device = "auto") -> torch.device:
    """``"auto"`` -> CUDA when available, else CPU; anything else is passed to torch.

    Example:
        >>> resolve_device("cpu")
        device(type='cpu')
    """
    if isinstance(device, str) and device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(device)


def describe_device(device: torch.device) -> str:
    """``cuda (<GPU name>)`` or ``cpu (<N> threads)``, for logs and results.

    Example:
        >>> describe_device(torch.device("cpu")).startswith("cpu (")
        True
    """
    if device.type == "cuda":
        return f"cuda ({torch.cuda.get_device_name(device)})"
    return f"cpu ({torch.get_num_threads()} threads)"


# --------------------------------------------------------------------------- data
class _Buffer:
    """Ring buffer of (observation, stage, max stage label) samples, numpy on the host.

    ``np.zeros`` maps pages lazily, so a large capacity costs memory only once it fills.
    """

    def __init__(self, layout: Mapping[str, tuple[tuple[int, ...], np.dtype]], capacity: int):
        self.capacity = int(capacity)
        self.obs = {
            k: np.zeros((self.capacity, *shape), dtype) for k, (shape, dtype) in layout.items()
        }
        self.stage = np.zeros(self.capacity, np.int16)
        self.label = np.zeros(self.capacity, np.int16)
        self.size = 0
        self._next = 0

    def add(self, obs: Mapping[str, np.ndarray], stage: np.ndarray, label: np.ndarray) -> None:
        n = len(stage)
        if n > self.capacity:  # keep the newest
            obs = {k: v[-self.capacity :] for k, v in obs.items()}
            stage, label, n = stage[-self.capacity :], label[-self.capacity :], self.capacity
        idx = (self._next + np.arange(n)) % self.capacity
        for k, arr in self.obs.items():
            arr[idx] = obs[k]
        self.stage[idx] = stage
        self.label[idx] = label
        self._next = int((self._next + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)

    def sample(self, rng: np.random.Generator, n: int) -> tuple[dict, np.ndarray, np.ndarray]:
        idx = np.sort(rng.integers(0, self.size, n))  # sorted: friendlier memory access
        return {k: v[idx] for k, v in self.obs.items()}, self.stage[idx], self.label[idx]

    def state(self) -> dict[str, Any]:
        n = self.size
        return {
            "obs": {k: torch.from_numpy(v[:n].copy()) for k, v in self.obs.items()},
            "stage": torch.from_numpy(self.stage[:n].copy()),
            "label": torch.from_numpy(self.label[:n].copy()),
            "next": self._next,
        }

    def load_state(self, state: Mapping[str, Any]) -> None:
        self.size, self._next = 0, 0
        stage = state["stage"].numpy()
        if len(stage):
            self.add({k: v.numpy() for k, v in state["obs"].items()}, stage, state["label"].numpy())
            self._next = int(state["next"]) % self.capacity


def _field(episode: Any, *names: str) -> Any:
    for name in names:
        if isinstance(episode, Mapping) and name in episode:
            return episode[name]
        if hasattr(episode, name):
            return getattr(episode, name)
    raise TypeError(
        f"a demo episode needs one of the fields {names}; got {type(episode).__name__} "
        "(expected a stagegym.demos episode or a mapping with 'observations' and 'rewards')"
    )


def _load_demos(
    demos: Any, match: Mapping[str, Any] | None = None, num_stages: int | None = None
) -> Iterable[Any]:
    """Episodes from a DemoDataset, a path, a task id or an iterable of episodes.

    ``match`` holds the env's ``image_size``/``cameras``/``obs_mode`` and, from the wrappers,
    its ``env_id``. A task id, or a compact file (states, no observations), is rendered with
    those settings so that the observations fit the env; a file that stores observations is
    read as it is. A file or dataset recorded on another task, or with another stage count
    than ``num_stages``, is refused with :class:`~stagegym.demos.DemoMismatchError` before
    any observation is read.
    """
    if demos is None:
        return []
    match = dict(match or {})
    env_id = match.pop("env_id", None)
    if isinstance(demos, str | os.PathLike):
        try:
            from stagegym import demos as demo_io
        except ImportError as exc:
            raise ImportError(
                f"demos={str(demos)!r} needs stagegym.demos to read it ({exc}); pass the "
                "episodes themselves instead"
            ) from exc
        if Path(demos).exists() or Path(demos).suffix in (".hdf5", ".h5"):
            header = demo_io.load(demos, render=False)
            _check_demo_header(header, env_id, num_stages)
            if not header.compact:  # stored observations are used as they are
                return header
            header.close()  # a compact file is rendered like the env
            return demo_io.load(demos, **match)
        from stagegym.specs import get_spec

        # the bare name: the loader reads an id with a "/" as a path
        dataset = demo_io.load(get_spec(str(demos)).name, **match)
        _check_demo_header(dataset, env_id, num_stages)
        return dataset
    if isinstance(demos, Mapping):
        raise TypeError(
            "demos= takes a DemoDataset, a path, a task id or an iterable of episodes, "
            "not a single mapping (wrap one episode in a list)"
        )
    if not isinstance(demos, Iterable):
        raise TypeError(
            f"demos= takes a DemoDataset, a path, a task id or an iterable of episodes; got "
            f"{type(demos).__name__}"
        )
    _check_demo_header(demos, env_id, num_stages)
    return demos


def _check_demo_header(dataset: Any, env_id: str | None, num_stages: int | None) -> None:
    """Refuse demos whose header names another task or stage count (a DemoDataset has both;
    plain iterables of episodes have neither and are checked episode by episode later)."""
    file_id, file_stages = getattr(dataset, "env_id", None), getattr(dataset, "num_stages", None)
    where = getattr(dataset, "path", "the demos")
    problems = []
    if env_id is not None and file_id is not None and file_id != env_id:
        problems.append(f"they were recorded on {file_id!r}, the env is {env_id!r}")
    if num_stages is not None and file_stages is not None and int(file_stages) != num_stages:
        problems.append(f"they have {file_stages} stages, the env {num_stages}")
    if problems:
        from stagegym.demos import DemoMismatchError

        raise DemoMismatchError(
            f"{where}: these demos do not fit the env: "
            + "; ".join(problems)
            + " (pass the demos of the env's task, e.g. its task id)"
        )


# --------------------------------------------------------------------------- learner
class StageRewardLearner:
    """Encoder, stage discriminators, sample buffers and optimiser of the learned reward.

    Used through :class:`DiscriminatorRewardWrapper` / :class:`DiscriminatorRewardVectorWrapper`
    (their keyword arguments are documented there); public so that several wrappers can share
    one and tools can call :meth:`reward`, :meth:`add_episode` and :meth:`update` directly.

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
        *,
        demos: Any = None,
        encoder: str | Encoder = "default",
        beta: float = 1.0 / 3.0,
        demo_ratio: float = 0.5,
        update_every: int = 100,
        gradient_steps: int = 20,
        batch_size: int = 256,
        lr: float = 3e-4,
        hidden_dim: int = 32,
        capacity: int = 100_000,
        train_encoder: bool | None = None,
        device: str | torch.device = "auto",
        seed: int | None = None,
        demo_match: Mapping[str, Any] | None = None,
        num_threads: int | None = 1,
    ) -> None:
        if not isinstance(observation_space, spaces.Dict):
            raise TypeError(
                "the learned stage reward needs a Dict observation space (a StageGym env), "
                f"got {observation_space}"
            )
        if not 0.0 <= demo_ratio <= 1.0:
            raise ValueError(f"demo_ratio must be in [0, 1], got {demo_ratio}")
        for name, value in (
            ("update_every", update_every),
            ("batch_size", batch_size),
            ("capacity", capacity),
        ):
            if int(value) < 1:
                raise ValueError(f"{name} must be >= 1, got {value}")
        if int(gradient_steps) < 0:
            raise ValueError(f"gradient_steps must be >= 0, got {gradient_steps}")
        self.observation_space = observation_space
        self.num_stages = int(num_stages)
        self.beta = check_beta(beta)
        self.demo_ratio = float(demo_ratio)
        self.update_every = int(update_every)
        self.gradient_steps = int(gradient_steps)
        self.batch_size = int(batch_size)
        self.lr = float(lr)
        self.device = resolve_device(device)
        self.num_threads = num_threads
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
                self.feature_dim, self.num_stages, hidden_dim=hidden_dim
            ).to(self.device)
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
        self.online = _Buffer(self._layout, capacity)
        self.demos: _Buffer | None = None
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
        """Label one trajectory with its maximum stage labels and store it.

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
        labels = max_stage_labels(stages)
        if isinstance(self.encoder, StageEncoder):
            self.encoder.update_normalizer(obs)
        if demo:
            need = (0 if self.demos is None else self.demos.size) + len(stages)
            if self.demos is None or need > self.demos.capacity:
                self.demos = self._grown(self.demos, max(need, 2 * need - len(stages)))
            self.demos.add(obs, stages, labels)
        else:
            self.online.add(obs, stages, labels)

    def add_demos(self, demos: Any, *, match: Mapping[str, Any] | None = None) -> int:
        """Store demo episodes (see ``demos=`` of the wrapper); returns how many were added.
        ``match``: the env's ``image_size``/``cameras``/``obs_mode``, used to render the
        shipped demos of a task id like the env."""
        count = 0
        for i, episode in enumerate(_load_demos(demos, match, self.num_stages)):
            obs = _field(episode, "observations", "obs")
            rewards = np.asarray(_field(episode, "rewards"))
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

    def _grown(self, buffer: _Buffer | None, capacity: int) -> _Buffer:
        """A copy of ``buffer`` with room for ``capacity`` samples (demo buffers grow, and
        doubling keeps adding many episodes linear)."""
        new = _Buffer(self._layout, capacity)
        if buffer is not None and buffer.size:
            n = buffer.size
            new.add({k: v[:n] for k, v in buffer.obs.items()}, buffer.stage[:n], buffer.label[:n])
        return new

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
        the learner) torch's default thread pool spends its time waiting on busy cores; one
        thread measured 17x faster per update there and no slower on an idle machine.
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
    def _sample(self) -> tuple[dict, np.ndarray, np.ndarray] | None:
        sources = [b for b in (self.demos, self.online) if b is not None and b.size > 0]
        if not sources:
            return None
        if len(sources) == 1:
            return sources[0].sample(self._rng, self.batch_size)
        n_demo = round(self.batch_size * self.demo_ratio)
        parts = [
            b.sample(self._rng, n)
            for b, n in ((self.demos, n_demo), (self.online, self.batch_size - n_demo))
            if n > 0 and b is not None
        ]
        obs = {k: np.concatenate([p[0][k] for p in parts]) for k in self.keys}
        return obs, np.concatenate([p[1] for p in parts]), np.concatenate([p[2] for p in parts])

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
            obs, stage, label = batch
            self.discriminators.train()
            if self.train_encoder:
                self.encoder.train()
            stage_t = torch.as_tensor(stage.astype(np.int64), device=self.device)
            label_t = torch.as_tensor(label.astype(np.int64), device=self.device)
            z = self._encode(self._to_torch(obs), train=True)
            loss = self.discriminators.loss(z, stage_t, label_t)
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.optimizer.step()
            self.num_updates += 1
            stats = {"loss": float(loss.detach())}
        if steps and stats:
            stats.update(self._accuracy(z.detach(), stage_t, label_t))
            self.last_stats = stats
        return stats

    def _accuracy(
        self, z: torch.Tensor, stage: torch.Tensor, label: torch.Tensor
    ) -> dict[str, float]:
        with torch.no_grad():
            pred = self.discriminators.logits(z, stage) > 0
        target = label > stage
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
    def _config(self) -> dict[str, Any]:
        return {
            "num_stages": self.num_stages,
            "keys": list(self.keys),
            "feature_dim": self.feature_dim,
            "beta": self.beta,
            "default_encoder": isinstance(self.encoder, StageEncoder),
        }

    def state_dict(self, *, buffers: bool = False) -> dict[str, Any]:
        """Everything needed to resume (weights, optimiser, counters, sampling RNG); with
        ``buffers=True`` also the stored samples (demos and online)."""
        state: dict[str, Any] = {
            "format_version": _FORMAT_VERSION,
            "config": self._config(),
            "discriminators": self.discriminators.state_dict(),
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
        mine, theirs = self._config(), dict(state["config"])
        diff = {
            k: (theirs.get(k), v) for k, v in mine.items() if k != "beta" and theirs.get(k) != v
        }
        if diff:
            raise ValueError(
                "reward checkpoint does not fit this learner: "
                + ", ".join(f"{k}: checkpoint {a!r} vs here {b!r}" for k, (a, b) in diff.items())
            )
        self.discriminators.load_state_dict(state["discriminators"])
        if isinstance(self.encoder, nn.Module) and state["encoder"] is not None:
            self.encoder.load_state_dict(state["encoder"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.num_updates = int(state["num_updates"])
        self.env_steps = int(state["env_steps"])
        self._since_update = int(state["since_update"])
        self._rng.bit_generator.state = state["rng"]
        if state.get("online") is not None:
            self.online.load_state(state["online"])
        if state.get("demos") is not None:
            self.demos = _Buffer(self._layout, len(state["demos"]["stage"]))
            self.demos.load_state(state["demos"])

    def save(self, path: str | os.PathLike, *, buffers: bool = False) -> Path:
        """Write :meth:`state_dict` to ``path`` with ``torch.save``; returns the path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        torch.save(self.state_dict(buffers=buffers), path)
        return path

    def load(self, path: str | os.PathLike) -> None:
        """Restore a file written by :meth:`save` (tensors and plain types only)."""
        state = torch.load(Path(path), map_location=self.device, weights_only=True)
        self.load_state_dict(state)


def _learner_from(
    observation_space: spaces.Dict, num_stages: int, learner: StageRewardLearner | None, **kwargs
) -> StageRewardLearner:
    if learner is None:
        return StageRewardLearner(observation_space, num_stages, **kwargs)
    if learner.num_stages != num_stages:
        raise ValueError(
            f"the shared learner has num_stages={learner.num_stages}, this env {num_stages}"
        )
    return learner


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


# --------------------------------------------------------------------------- wrappers
class DiscriminatorRewardWrapper(gym.Wrapper):
    """Return DEMO3's learned dense stage reward, learning it online (module docstring).

    Args:
        env: a StageGym env (``reward_mode="stages"``, the default).
        demos: a ``stagegym.demos`` DemoDataset, a demo file path, a task id (its default
            demo file), or an iterable of episodes with ``observations`` (dict of ``T+1``-row
            arrays) and ``rewards`` (``T`` stage rewards), as objects or mappings.
        encoder: ``"default"`` (:class:`~stagegym.wrappers.encoders.StageEncoder`, trained
            with the discriminators) or any ``nn.Module``/callable mapping a dict of batched
            tensors (images ``uint8`` HWC, vectors ``float32``) to ``(batch, features)``;
            a custom one is frozen unless ``train_encoder=True``.
        beta: scale of the learned term, in ``[0, 1/3]``.
        demo_ratio: fraction of each batch drawn from the demos (when there are both).
        update_every: env steps between updates; gradient_steps: Adam steps per update.
            The defaults (20 every 100) give 0.2 discriminator steps per env step; DEMO3
            updates them with its world model, 1 per env step. The learned term drifts as
            the discriminators learn, as it does in the paper: off-policy learners keep the
            reward they saw when the sample was stored.
        batch_size, lr, hidden_dim: as in the paper (256, 3e-4, 32).
        capacity: online buffer size in samples (pages are only used as it fills).
        device: ``"auto"`` (CUDA if available), ``"cpu"``, ``"cuda:0"``, ...
        seed: seeds the initialisation and batch sampling.
        num_threads: CPU threads for the learner's torch ops (restored afterwards; ``None``
            keeps torch's setting). One is fastest for these small nets and immune to an
            oversubscribed machine.
        learner: share an existing :class:`StageRewardLearner` (other kwargs then unused).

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

    def __init__(
        self,
        env: gym.Env,
        demos: Any = None,
        encoder: str | Encoder = "default",
        beta: float = 1.0 / 3.0,
        demo_ratio: float = 0.5,
        update_every: int = 100,
        batch_size: int = 256,
        lr: float = 3e-4,
        device: str | torch.device = "auto",
        *,
        gradient_steps: int = 20,
        hidden_dim: int = 32,
        capacity: int = 100_000,
        train_encoder: bool | None = None,
        seed: int | None = None,
        num_threads: int | None = 1,
        learner: StageRewardLearner | None = None,
    ) -> None:
        super().__init__(env)
        _check_reward_mode(getattr(env.unwrapped, "reward_mode", None))
        num_stages = getattr(env.unwrapped, "num_stages", None)
        if num_stages is None:
            raise TypeError(
                f"DiscriminatorRewardWrapper needs a StageGym env (env.unwrapped.num_stages); "
                f"got {env.unwrapped}"
            )
        self.learner = _learner_from(
            env.observation_space,
            int(num_stages),
            learner,
            demos=demos,
            encoder=encoder,
            beta=beta,
            demo_ratio=demo_ratio,
            update_every=update_every,
            gradient_steps=gradient_steps,
            batch_size=batch_size,
            lr=lr,
            hidden_dim=hidden_dim,
            capacity=capacity,
            train_encoder=train_encoder,
            device=device,
            seed=seed,
            num_threads=num_threads,
            demo_match=_env_config(env.unwrapped),
        )
        self._episode = _Episode()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        self._episode.flush(self.learner)  # an episode cut short still teaches
        return self.env.reset(seed=seed, options=options)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        stage = int(info["stage"])
        dense, learned = self.learner.reward({k: obs[k][None] for k in self.learner.keys}, [stage])
        info["stage_reward"] = float(reward)
        info["learned_reward"] = float(learned[0])
        self._episode.append(obs, stage, self.learner.keys)
        if terminated or truncated:
            self._episode.flush(self.learner)
        self.learner.on_env_steps(1)
        return obs, float(dense[0]), terminated, truncated, info

    def save(self, path: str | os.PathLike, *, buffers: bool = False) -> Path:
        """Save the learner (see :meth:`StageRewardLearner.save`)."""
        return self.learner.save(path, buffers=buffers)

    def load(self, path: str | os.PathLike) -> None:
        """Load a learner saved with :meth:`save`."""
        self.learner.load(path)


class DiscriminatorRewardVectorWrapper(gym.vector.VectorWrapper):
    """The learned dense stage reward for a vector env: one learner for all sub-envs.

    Takes the same keyword arguments as :class:`DiscriminatorRewardWrapper`; ``info`` gets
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

    def __init__(
        self,
        env: gym.vector.VectorEnv,
        demos: Any = None,
        encoder: str | Encoder = "default",
        beta: float = 1.0 / 3.0,
        demo_ratio: float = 0.5,
        update_every: int = 100,
        batch_size: int = 256,
        lr: float = 3e-4,
        device: str | torch.device = "auto",
        *,
        gradient_steps: int = 20,
        hidden_dim: int = 32,
        capacity: int = 100_000,
        train_encoder: bool | None = None,
        seed: int | None = None,
        num_threads: int | None = 1,
        learner: StageRewardLearner | None = None,
    ) -> None:
        super().__init__(env)
        _check_reward_mode(env.get_attr("reward_mode")[0])
        num_stages = int(env.get_attr("num_stages")[0])
        self.autoreset_mode = env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        if self.autoreset_mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(
                "DiscriminatorRewardVectorWrapper supports the NextStep and SameStep autoreset "
                f"modes, got {self.autoreset_mode}"
            )
        self.learner = _learner_from(
            env.single_observation_space,
            num_stages,
            learner,
            demos=demos,
            encoder=encoder,
            beta=beta,
            demo_ratio=demo_ratio,
            update_every=update_every,
            gradient_steps=gradient_steps,
            batch_size=batch_size,
            lr=lr,
            hidden_dim=hidden_dim,
            capacity=capacity,
            train_encoder=train_encoder,
            device=device,
            seed=seed,
            num_threads=num_threads,
            demo_match={
                **{n: env.get_attr(n)[0] for n in ("image_size", "cameras", "obs_mode")},
                "env_id": env.get_attr("task")[0].id,
            },
        )
        self._episodes = [_Episode() for _ in range(self.num_envs)]
        self._autoreset = np.zeros(self.num_envs, bool)

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        for episode in self._episodes:
            episode.flush(self.learner)
        self._autoreset[:] = False
        return self.env.reset(seed=seed, options=options)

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
        dense, learned = self.learner.reward(scored, stages)
        out = np.where(valid, dense, rewards).astype(np.float64)
        learned = np.where(valid, learned, 0.0)
        info = dict(info)
        info["stage_reward"] = np.asarray(rewards, dtype=np.float64)
        info["learned_reward"] = learned
        info["_stage_reward"] = valid.copy()
        info["_learned_reward"] = valid.copy()
        for i in range(self.num_envs):
            if not valid[i]:
                continue
            self._episodes[i].append({k: scored[k][i] for k in keys}, int(stages[i]), keys)
            if done[i]:
                self._episodes[i].flush(self.learner)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            self._autoreset = done.copy()
        self.learner.on_env_steps(int(valid.sum()))
        return obs, out, terminated, truncated, info

    def save(self, path: str | os.PathLike, *, buffers: bool = False) -> Path:
        """Save the learner (see :meth:`StageRewardLearner.save`)."""
        return self.learner.save(path, buffers=buffers)

    def load(self, path: str | os.PathLike) -> None:
        """Load a learner saved with :meth:`save`."""
        self.learner.load(path)
