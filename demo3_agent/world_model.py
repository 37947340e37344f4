"""The TD-MPC2 world model with DEMO3's stage discriminators.

One encoder per observation key (conv for ``rgb_*``, MLP for vectors), their SimNorm
embeddings averaged into the latent ``z``; latent dynamics; a two-hot reward head; a Q
ensemble with a polyak-averaged target copy; a squashed-Gaussian policy prior; and
:class:`stagegym.reward.StageDiscriminators`, on ``z`` or (``disc_input="obs"``) on the
observations through their own :class:`stagegym.reward.StageEncoder`.

Example:
    >>> import torch
    >>> from gymnasium import spaces
    >>> from demo3_agent.config import Demo3Config
    >>> cfg = Demo3Config(task="StageGym/ToyPickPlace-v0", model_size="1M", num_q=2)
    >>> obs_space = {"rgb_top": (64, 64, 3), "proprio": (5,)}
    >>> wm = WorldModel(cfg, obs_space, action_dim=3, num_stages=2)
    >>> obs = {"rgb_top": torch.zeros(4, 64, 64, 3, dtype=torch.uint8),
    ...        "proprio": torch.zeros(4, 5)}
    >>> z = wm.encode(obs)
    >>> z.shape, wm.next(z, torch.zeros(4, 3)).shape, wm.Q(z, torch.zeros(4, 3)).shape
    (torch.Size([4, 128]), torch.Size([4, 128]), torch.Size([2, 4, 101]))
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence

import numpy as np
import torch
from gymnasium import spaces
from torch import nn

from demo3_agent.config import Demo3Config
from demo3_agent.layers import Ensemble, SimNorm, conv_encoder, mlp
from demo3_agent.math import gaussian_logprob, log_std, squash, two_hot_inv
from stagegym.core import is_image_key
from stagegym.reward import StageDiscriminators, StageEncoder
from stagegym.reward.config import ACTIVATIONS
from stagegym.reward.discriminators import neighbour_targets

__all__ = ["WorldModel"]


class WorldModel(nn.Module):
    """Encoders, dynamics, reward, Q ensemble (+ target), policy prior, discriminators.

    ``obs_shapes`` maps each observation key the agent uses to its shape (HWC for images).
    """

    def __init__(
        self,
        cfg: Demo3Config,
        obs_shapes: Mapping[str, Sequence[int]],
        action_dim: int,
        num_stages: int,
    ) -> None:
        super().__init__()
        self.cfg = cfg
        self.action_dim = action_dim
        self.num_stages = num_stages
        encoders = {}
        for key, shape in obs_shapes.items():
            if is_image_key(key):
                if shape[0] != shape[1]:
                    raise ValueError(f"{key}: square images expected, got {tuple(shape)}")
                encoders[key] = conv_encoder(
                    shape[0], cfg.latent_dim, cfg.simnorm_dim, channels=cfg.num_channels
                )
            else:
                encoders[key] = mlp(
                    int(shape[0]), [cfg.enc_dim], cfg.latent_dim, out_act=SimNorm(cfg.simnorm_dim)
                )
        self.encoders = nn.ModuleDict(encoders)
        za = cfg.latent_dim + action_dim
        hidden = [cfg.mlp_dim, cfg.mlp_dim]
        self.dynamics = mlp(za, hidden, cfg.latent_dim, out_act=SimNorm(cfg.simnorm_dim))
        self.reward = mlp(za, hidden, cfg.num_bins)
        self.pi = mlp(cfg.latent_dim, hidden, 2 * action_dim)
        self.Qs = Ensemble(cfg.num_q, za, hidden, cfg.num_bins, dropout=cfg.dropout)
        self.target_Qs = copy.deepcopy(self.Qs).requires_grad_(False)
        self.disc_encoder: StageEncoder | None = None
        disc_features = cfg.latent_dim
        if cfg.disc_input == "obs":
            self.disc_encoder = StageEncoder(_obs_space(obs_shapes))
            disc_features = self.disc_encoder.feature_dim
        self.discriminators = StageDiscriminators(
            disc_features,
            num_stages,
            hidden_dim=cfg.disc_dim,
            activation=getattr(nn, ACTIVATIONS[cfg.disc_activation]),
            num_layers=cfg.disc_layers,
        )
        # the slowly updated copy whose estimates the bootstrapped targets read
        self.target_discriminators: StageDiscriminators | None = None
        if cfg.disc_bootstrap:
            self.target_discriminators = copy.deepcopy(self.discriminators).requires_grad_(False)
        # the copy that scores the reward targets' term, where it lags the trained ones
        self.term_discriminators: StageDiscriminators | None = None
        self.term_disc_encoder: StageEncoder | None = None
        if cfg.term_tau < 1.0:
            self.term_discriminators = copy.deepcopy(self.discriminators).requires_grad_(False)
            if self.disc_encoder is not None:
                self.term_disc_encoder = copy.deepcopy(self.disc_encoder).requires_grad_(False)
        # TD-MPC2 initialises the last layers of reward and Q to zero: value 0 at start
        nn.init.zeros_(self.reward[-1].weight)
        nn.init.zeros_(self.reward[-1].bias)
        nn.init.zeros_(self.Qs.linears[-1].weight)
        nn.init.zeros_(self.Qs.linears[-1].bias)
        self.target_Qs.load_state_dict(self.Qs.state_dict())

    def disc_parameters(self) -> list[nn.Parameter]:
        """The discriminators' parameters, with their own encoder's where they have one."""
        own = [] if self.disc_encoder is None else list(self.disc_encoder.parameters())
        return [*self.discriminators.parameters(), *own]

    def disc_logits(
        self,
        stage: torch.Tensor,
        z: torch.Tensor | None = None,
        obs: Mapping[str, torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """Each sample's own stage's discriminator logit, shaped like ``stage``: on ``obs``
        with ``disc_input="obs"``, else on the latents ``z``."""
        return self.discriminators.logits(self._disc_features(stage, z, obs), stage)

    @torch.no_grad()
    def term_logits(
        self,
        stage: torch.Tensor,
        z: torch.Tensor | None = None,
        obs: Mapping[str, torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """:meth:`disc_logits` from the discriminators that score the learned term: their
        copy that follows the trained ones at ``term_tau``, or the trained ones at 1."""
        if self.term_discriminators is None:
            return self.disc_logits(stage, z, obs)
        features = self._disc_features(stage, z, obs, self.term_disc_encoder)
        return self.term_discriminators.logits(features, stage)

    def disc_loss(
        self,
        stage: torch.Tensor,
        target: torch.Tensor,
        z: torch.Tensor | None = None,
        obs: Mapping[str, torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """The discriminators' loss (:meth:`stagegym.reward.StageDiscriminators.loss`) on
        ``obs`` with ``disc_input="obs"``, else on ``z``, against ``target`` with its zero
        targets lent by passing neighbours (``disc_neighbour_radius``)."""
        features = self._disc_features(stage, z, obs)
        target = self._lent_targets(features, stage, target)
        return self.discriminators.loss(features, stage, target)

    def disc_loss_and_logits(
        self,
        stage: torch.Tensor,
        target: torch.Tensor,
        z: torch.Tensor | None = None,
        obs: Mapping[str, torch.Tensor] | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`disc_loss` and the detached :meth:`disc_logits` of the same batch from one
        encoder and discriminator pass (for the reward targets of the states they train on)."""
        features = self._disc_features(stage, z, obs)
        every = self.discriminators.all_logits(features)
        target = self._lent_targets(features, stage, target)
        loss = self.discriminators.loss_of(every, stage, target)
        return loss, self.discriminators.pick(every.detach(), stage)

    @torch.no_grad()
    def disc_target_probability(
        self,
        stage: torch.Tensor,
        z: torch.Tensor | None = None,
        obs: Mapping[str, torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """The slowly updated discriminators' probability that each sample passes its stage
        (``disc_bootstrap``), on the trained features of ``obs`` or ``z``."""
        if self.target_discriminators is None:
            raise ValueError("disc_target_probability needs disc_bootstrap")
        features = self._disc_features(stage, z, obs)
        return torch.sigmoid(self.target_discriminators.logits(features, stage))

    def _lent_targets(
        self, features: torch.Tensor, stage: torch.Tensor, target: torch.Tensor
    ) -> torch.Tensor:
        """:func:`stagegym.reward.discriminators.neighbour_targets` at
        ``disc_neighbour_radius``."""
        return neighbour_targets(features, stage, target, self.cfg.disc_neighbour_radius)

    def _disc_features(
        self,
        stage: torch.Tensor,
        z: torch.Tensor | None,
        obs: Mapping[str, torch.Tensor] | None,
        encoder: StageEncoder | None = None,
    ) -> torch.Tensor:
        if encoder is None:
            encoder = self.disc_encoder
        if encoder is None:
            if z is None:
                raise ValueError("discriminators on the latent need z")
            return z.float()
        if obs is None:
            raise ValueError("discriminators on the observations need obs")
        lead = stage.shape  # e.g. (H, B): the encoder takes one batch axis
        flat = {k: obs[k].reshape(-1, *obs[k].shape[len(lead) :]) for k in encoder.keys}
        return encoder(flat).reshape(*lead, -1)

    # -------------------------------------------------------------- encoding and model
    def encode(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """Latent of a batch of observations (images ``(..., H, W, 3)`` uint8)."""
        embeddings = []
        for key, encoder in self.encoders.items():
            x = obs[key]
            if is_image_key(key):
                lead = x.shape[:-3]
                x = x.reshape(-1, *x.shape[-3:]).permute(0, 3, 1, 2)
                if self.cfg.bf16 and x.device.type == "cpu":
                    x = x.contiguous(memory_format=torch.channels_last)
                embeddings.append(encoder(x).reshape(*lead, -1))
            else:
                embeddings.append(encoder(x.float()))
        return torch.stack(embeddings).mean(0)

    def next(self, z: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        return self.dynamics(torch.cat([z, a], -1))

    def reward_logits(self, z: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        return self.reward(torch.cat([z, a], -1))

    def reward_value(self, z: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        return two_hot_inv(self.reward_logits(z, a), self.cfg.vmin, self.cfg.vmax)

    def Q(
        self,
        z: torch.Tensor,
        a: torch.Tensor,
        members: Sequence[int] | torch.Tensor | None = None,
        target: bool = False,
    ) -> torch.Tensor:
        """Q logits ``(E, ..., num_bins)`` of the chosen members (all by default)."""
        net = self.target_Qs if target else self.Qs
        return net(torch.cat([z, a], -1), members)

    def Q_value(
        self,
        z: torch.Tensor,
        a: torch.Tensor,
        *,
        target: bool = False,
        reduce: str = "avg",
        count: int = 2,
    ) -> torch.Tensor:
        """Scalar Q ``(..., 1)`` from ``count`` random ensemble members (``avg`` or ``min``;
        two, as TD-MPC2 does; 0: every member): only the chosen heads are evaluated."""
        members = _draw_members(self.cfg.num_q, count) if count else None
        values = two_hot_inv(self.Q(z, a, members, target=target), self.cfg.vmin, self.cfg.vmax)
        return values.min(0).values if reduce == "min" else values.mean(0)

    def policy(
        self, z: torch.Tensor, *, deterministic: bool = False
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """A squashed-Gaussian action and its log-probability / entropy terms."""
        mu, raw_log_std = self.pi(z).chunk(2, -1)
        log_sigma = log_std(raw_log_std, self.cfg.log_std_min, self.cfg.log_std_max)
        eps = torch.randn_like(mu)
        pre = mu if deterministic else mu + eps * log_sigma.exp()
        log_prob = gaussian_logprob(eps, log_sigma)
        mean, action, log_prob = squash(mu, pre, log_prob)
        return (mean if deterministic else action), {"log_prob": log_prob, "mean": mean}

    def log_prob_of(
        self, z: torch.Tensor, action: torch.Tensor, min_log_std: float | None = None
    ) -> torch.Tensor:
        """``log pi(action | z)`` of a given (demo) action in ``(-1, 1)``: the BC loss.

        ``min_log_std`` floors the policy's log std in this likelihood. Scripted demos are
        near-deterministic and often saturated (|a| = 1, i.e. +-3.8 before the tanh), and
        without a floor the likelihood is maximised by shrinking sigma on the easy dimensions
        while the mean of the others stays wrong (on the built-in task the BC policy then
        succeeds 0/10 with a very low loss); with the floor the loss is a scaled squared error
        in the pre-tanh space and the same demos give 10/10."""
        mu, raw_log_std = self.pi(z).chunk(2, -1)
        log_sigma = log_std(raw_log_std, self.cfg.log_std_min, self.cfg.log_std_max)
        if min_log_std is not None:
            log_sigma = log_sigma.clamp(min=min_log_std)
        clipped = action.clamp(-0.999, 0.999)
        pre = torch.atanh(clipped)
        eps = (pre - mu) / log_sigma.exp()
        log_prob = gaussian_logprob(eps, log_sigma)
        return log_prob - torch.log(1 - clipped.pow(2) + 1e-6).sum(-1, keepdim=True)

    @torch.no_grad()
    def soft_update_target(self) -> None:
        """Move the slowly updated copies towards what they follow: the target Q ensemble
        and the bootstrap's discriminators at ``tau``, the term's at ``term_tau``."""
        _follow(self.target_Qs, self.Qs, self.cfg.tau)
        if self.target_discriminators is not None:
            _follow(self.target_discriminators, self.discriminators, self.cfg.tau)
        if self.term_discriminators is not None:
            _follow(self.term_discriminators, self.discriminators, self.cfg.term_tau)
        if self.term_disc_encoder is not None:
            assert self.disc_encoder is not None
            _follow(self.term_disc_encoder, self.disc_encoder, self.cfg.term_tau)


@torch.no_grad()
def _follow(follower: nn.Module, trained: nn.Module, rate: float) -> None:
    """Polyak-average ``follower``'s parameters ``rate`` of the way to ``trained``'s; buffers
    (running input statistics: the data's, not learned) are copied outright."""
    for p, tp in zip(trained.parameters(), follower.parameters(), strict=True):
        tp.lerp_(p, rate)
    for b, tb in zip(trained.buffers(), follower.buffers(), strict=True):
        tb.copy_(b)


# an operator of its own, opaque to torch.compile: a compiled caller would otherwise
# specialise on each draw, or mis-compile the slice
@torch.library.custom_op(
    "demo3::draw_members", mutates_args=(), tags=(torch.Tag.nondeterministic_seeded,)
)
def _draw_members(num_q: int, count: int) -> torch.Tensor:
    """``count`` distinct ensemble members at random."""
    return torch.randperm(num_q)[:count]


@_draw_members.register_fake
def _draw_members_shape(num_q: int, count: int) -> torch.Tensor:
    return torch.empty(count, dtype=torch.long)


def _obs_space(obs_shapes: Mapping[str, Sequence[int]]) -> spaces.Dict:
    """A ``Dict`` space for ``obs_shapes``: uint8 images, float vectors."""
    return spaces.Dict({
        k: spaces.Box(0, 255, tuple(shape), np.uint8) if is_image_key(k)
        else spaces.Box(-np.inf, np.inf, tuple(shape), np.float32)
        for k, shape in obs_shapes.items()
    })  # fmt: skip
