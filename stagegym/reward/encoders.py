"""The default observation encoder of the learned stage reward.

:class:`StageEncoder` maps a StageGym observation dict to one feature vector: a small conv
net per ``rgb_*`` key and one MLP on the concatenated vector keys (``proprio``, plus ``goal``
and ``state`` when the env has them). It is trained together with the stage discriminators
by :class:`~stagegym.reward.StageRewardLearner`, so it stays small: the
discriminators only need to tell "on track for the next stage" from "not", not to plan.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from gymnasium import spaces

from stagegym.extras import missing_extra

try:
    import torch
except ImportError as exc:  # not in the core install
    raise missing_extra("torch", "reward", __name__, exc) from exc
from torch import nn
from torch.nn import functional as F

from stagegym.core import is_image_key

__all__ = ["StageEncoder", "default_encoder_keys"]


def default_encoder_keys(observation_space: spaces.Dict) -> tuple[str, ...]:
    """Every ``rgb_*`` image key and every 1-D vector key of a StageGym observation space.

    Example:
        >>> import gymnasium as gym, stagegym
        >>> env = gym.make("StageGym/ToyPickPlace-v0", obs_mode="rgb+state")
        >>> default_encoder_keys(env.observation_space)
        ('rgb_hand', 'rgb_top', 'proprio', 'state')
    """
    images = [k for k, s in observation_space.spaces.items() if _is_image(k, s)]
    vectors = [
        k
        for k, s in observation_space.spaces.items()
        if isinstance(s, spaces.Box) and len(s.shape) == 1 and k not in images
    ]
    return (*sorted(images), *sorted(vectors))


def _is_image(key: str, space: spaces.Space) -> bool:
    return (
        is_image_key(key)
        and isinstance(space, spaces.Box)
        and len(space.shape) == 3
        and space.shape[-1] == 3
    )


class _RunningNorm(nn.Module):
    """Per-feature running mean/variance (parallel Welford), saved with the state dict."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim, dtype=torch.float64))
        self.register_buffer("var", torch.ones(dim, dtype=torch.float64))
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))

    @torch.no_grad()
    def update(self, x: np.ndarray) -> None:
        x = torch.as_tensor(np.asarray(x, dtype=np.float64), device=self.mean.device)
        if x.numel() == 0:
            return
        n = float(x.shape[0])
        batch_mean = x.mean(0)
        batch_var = x.var(0, unbiased=False)
        total = self.count + n
        delta = batch_mean - self.mean
        self.mean += delta * n / total
        self.var = (
            self.var * self.count + batch_var * n + delta**2 * self.count * n / total
        ) / total
        self.count.fill_(total)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        std = self.var.clamp_min(1e-8).sqrt().to(x.dtype)
        normed = ((x - self.mean.to(x.dtype)) / std).clamp(-10.0, 10.0)
        # x itself before any update; a select, not a branch, so that a compiled caller
        # traces one graph
        return torch.where(self.count == 0, x, normed)


class StageEncoder(nn.Module):
    """Conv net per ``rgb_*`` key + MLP on the vector keys -> one feature vector.

    Images (``uint8`` HWC, batched) larger than ``image_resize`` are area-downsampled to it
    and rounded back to ``uint8`` (:meth:`preprocess`; the learner stores them that way, so
    224 px Meta-World frames cost what 64 px ones do, in memory and per batch), scaled to
    ``[-0.5, 0.5]``, then go through three stride-2 3x3 convs and a linear layer. Vector
    keys are concatenated, standardised with running statistics (:meth:`update_normalizer`,
    fed by the wrapper with every sample it stores) and, with ``vector_mlp``, go through a
    two-layer MLP; the per-key embeddings are then concatenated and layer-normalised
    (``feature_dim = embed_dim * groups``). Without images and without ``vector_mlp`` the
    features are the standardised vector itself, which the discriminators read directly.

    Args:
        observation_space: the env's ``Dict`` observation space.
        keys: keys to encode (default: :func:`default_encoder_keys`).
        embed_dim: embedding size per image key and for the vector group.
        image_resize: largest image side fed to the conv net.
        vector_mlp: embed the vector keys with an MLP (``None``: only beside images).

    Example:
        >>> import gymnasium as gym, stagegym
        >>> env = gym.make("StageGym/ToyPickPlace-v0")
        >>> enc = StageEncoder(env.observation_space)
        >>> obs, _ = env.reset(seed=0)
        >>> batch = {k: torch.as_tensor(v)[None] for k, v in obs.items()}
        >>> enc(batch).shape, enc.feature_dim
        (torch.Size([1, 192]), 192)
        >>> state = gym.make("StageGym/ToyPickPlace-v0", obs_mode="state", cameras=())
        >>> StageEncoder(state.observation_space).feature_dim  # proprio 5 + state 10, as is
        15
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        keys: Sequence[str] | None = None,
        *,
        embed_dim: int = 64,
        image_resize: int = 64,
        vector_mlp: bool | None = None,
    ) -> None:
        super().__init__()
        if not isinstance(observation_space, spaces.Dict):
            raise TypeError(
                f"StageEncoder needs a Dict observation space, got {type(observation_space)}"
            )
        keys = tuple(default_encoder_keys(observation_space) if keys is None else keys)
        missing = [k for k in keys if k not in observation_space.spaces]
        if missing:
            raise KeyError(
                f"StageEncoder: keys {missing} are not in the observation space "
                f"(has {list(observation_space.spaces)})"
            )
        self.image_keys = tuple(k for k in keys if _is_image(k, observation_space[k]))
        self.vector_keys = tuple(k for k in keys if k not in self.image_keys)
        for k in self.vector_keys:
            space = observation_space[k]
            if not (isinstance(space, spaces.Box) and len(space.shape) == 1):
                raise ValueError(
                    f"StageEncoder encodes rgb_* images (H, W, 3) and 1-D vectors; key {k!r} "
                    f"has space {space}"
                )
        if not keys:
            raise ValueError("StageEncoder needs at least one key to encode")
        self.keys = keys
        self.image_resize = int(image_resize)
        self.convs = nn.ModuleDict()
        for k in self.image_keys:
            h, w, _ = observation_space[k].shape
            side = min(max(h, w), self.image_resize)
            conv = nn.Sequential(
                nn.Conv2d(3, 16, 3, stride=2),
                nn.ReLU(),
                nn.Conv2d(16, 32, 3, stride=2),
                nn.ReLU(),
                nn.Conv2d(32, 32, 3, stride=2),
                nn.ReLU(),
                nn.Flatten(),
            )
            with torch.no_grad():
                flat = conv(torch.zeros(1, 3, side, side)).shape[-1]
            self.convs[k] = nn.Sequential(conv, nn.Linear(flat, embed_dim), nn.ELU())
        vector_dim = sum(observation_space[k].shape[0] for k in self.vector_keys)
        self.norm = _RunningNorm(vector_dim) if self.vector_keys else None
        if vector_mlp is None:
            vector_mlp = bool(self.image_keys)
        self.mlp = (
            nn.Sequential(nn.Linear(vector_dim, 128), nn.ELU(), nn.Linear(128, embed_dim), nn.ELU())
            if self.vector_keys and vector_mlp
            else None
        )
        if self.mlp is None and not self.image_keys:
            self.feature_dim = vector_dim
            self.out_norm: nn.Module = nn.Identity()
        else:
            vector_out = (embed_dim if self.mlp is not None else vector_dim) * bool(
                self.vector_keys
            )
            self.feature_dim = embed_dim * len(self.image_keys) + vector_out
            self.out_norm = nn.LayerNorm(self.feature_dim)

    def stored_shape(self, key: str, shape: tuple[int, ...]) -> tuple[int, ...]:
        """The shape of ``key``'s observations after :meth:`preprocess`."""
        if key in self.image_keys and max(shape[:2]) > self.image_resize:
            return (self.image_resize, self.image_resize, shape[2])
        return tuple(shape)

    def _downsample(self, images: torch.Tensor) -> torch.Tensor:
        x = images.permute(0, 3, 1, 2).float()
        x = F.interpolate(x, size=(self.image_resize, self.image_resize), mode="area")
        return x.round_().clamp_(0, 255).to(torch.uint8).permute(0, 2, 3, 1).contiguous()

    def preprocess(self, obs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Downsample large images once (batched numpy in and out); :meth:`forward` gives the
        same result on preprocessed and raw observations."""
        out = dict(obs)
        for k in self.image_keys:
            if k in obs and max(np.shape(obs[k])[1:3]) > self.image_resize:
                out[k] = self._downsample(torch.as_tensor(np.asarray(obs[k]))).numpy()
        return out

    def update_normalizer(self, obs: Mapping[str, np.ndarray]) -> None:
        """Fold a batch of observations (arrays with a leading batch axis) into the vector
        keys' running statistics."""
        if self.norm is not None:
            self.norm.update(np.concatenate([np.asarray(obs[k]) for k in self.vector_keys], -1))

    def forward(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        parts = []
        for k in self.image_keys:
            images = obs[k]
            if max(images.shape[1:3]) > self.image_resize:
                images = self._downsample(images)
            parts.append(self.convs[k](images.permute(0, 3, 1, 2).float() / 255.0 - 0.5))
        if self.norm is not None:
            vec = self.norm(torch.cat([obs[k].float() for k in self.vector_keys], dim=-1))
            parts.append(vec if self.mlp is None else self.mlp(vec))
        return self.out_norm(torch.cat(parts, dim=-1))
