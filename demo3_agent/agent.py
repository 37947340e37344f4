"""The DEMO3 agent: MPPI planning with the world model, the TD-MPC2 update with DEMO3's
stage-reward learning, and phase-1 behavioural cloning.

Example:
    >>> import numpy as np, torch
    >>> from demo3_agent.config import Demo3Config
    >>> cfg = Demo3Config(task="StageGym/ToyPickPlace-v0", model_size="1M", num_q=2,
    ...                   num_samples=32, num_elites=4, num_pi_trajs=4, iterations=2,
    ...                   batch_size=8, device="cpu")
    >>> agent = Demo3Agent(cfg, {"proprio": (5,)}, action_dim=3, num_stages=2)
    >>> action = agent.act({"proprio": np.zeros(5, np.float32)}, t0=True)
    >>> action.shape, bool(np.abs(action).max() <= 1)
    ((3,), True)
"""

from __future__ import annotations

import contextlib
import copy
import time
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F

from demo3_agent.config import Demo3Config
from demo3_agent.layers import fuse_activations
from demo3_agent.math import soft_ce
from demo3_agent.world_model import WorldModel
from stagegym.devices import describe_device, resolve_device
from stagegym.errors import RunWarning
from stagegym.reward import dense_reward, potential_shaped_reward
from stagegym.reward.discriminators import bootstrapped_targets

__all__ = ["Demo3Agent", "RunningScale", "adam", "resolve_device"]


def adam(params: Any, device: torch.device, **kwargs: Any) -> torch.optim.Adam:
    """``torch.optim.Adam``, fused into one kernel per step where the device has one.

    On a CPU core PyTorch's default Adam loops over the parameter tensors (foreach is
    CUDA-only by default); the fused step is the same update in about a fifth of the time
    (measured on the CPU sweep's model: 7.8 -> 1.7 ms per step, some 5 % of an env step).
    """
    fused = device.type in ("cpu", "cuda")
    return torch.optim.Adam(params, fused=fused or None, **kwargs)


#: what runs eagerly where a compiled part fails, for its warning
_DOING = {"planner": "planning", "update": "updating"}


def _bf16_supported(device: torch.device) -> bool:
    if device.type == "cuda":
        return torch.cuda.is_bf16_supported()
    amx = getattr(torch.cpu, "_is_amx_tile_supported", None)
    return bool(amx and amx())


class RunningScale:
    """A moving estimate of the 5-95 % percentile range of Q (normalises the policy loss)."""

    def __init__(self, tau: float, device: torch.device) -> None:
        self.tau = tau
        self.value = torch.ones(1, device=device)

    def update(self, x: torch.Tensor) -> None:
        q = torch.quantile(
            x.detach().float().flatten(), torch.tensor([0.05, 0.95], device=x.device)
        )
        self.value.lerp_((q[1] - q[0]).clamp(min=1.0).reshape(1), self.tau)

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        return x / self.value


class Demo3Agent:
    """Acts (plan or policy) and learns (world model + policy + discriminators).

    ``obs_shapes`` maps the observation keys the agent consumes to their shapes.
    """

    def __init__(
        self,
        cfg: Demo3Config,
        obs_shapes: Mapping[str, Sequence[int]],
        action_dim: int,
        num_stages: int,
    ) -> None:
        self.cfg = cfg
        self.device = resolve_device(cfg.device)
        self.obs_keys = list(obs_shapes)
        self.action_dim = action_dim
        self.num_stages = num_stages
        self.model = WorldModel(cfg, obs_shapes, action_dim, num_stages).to(self.device)
        self.discount = cfg.effective_discount
        self.autocast = cfg.bf16 and _bf16_supported(self.device)
        if self.autocast and self.device.type == "cpu":
            self.model.encoders.to(memory_format=torch.channels_last)
        m = self.model
        self.optim = adam(
            [
                {"params": m.encoders.parameters(), "lr": cfg.lr * cfg.enc_lr_scale},
                {"params": [*m.dynamics.parameters(), *m.reward.parameters(), *m.Qs.parameters()]},
                {"params": m.disc_parameters(), "lr": cfg.disc_lr},
            ],
            self.device,
            lr=cfg.lr,
        )
        self.pi_optim = adam(m.pi.parameters(), self.device, lr=cfg.lr, eps=1e-5)
        self.bc_optim = adam(
            [*m.encoders.parameters(), *m.pi.parameters()], self.device, lr=cfg.bc_lr
        )
        self.scale = RunningScale(cfg.tau, self.device)
        self.bc_model: WorldModel | None = None  # the frozen phase-1 policy
        self.disc_updates = 0  # discriminator updates so far (gates the learned term)
        self._prev_mean: torch.Tensor | None = None
        # temporal weights rho^t for the H model steps and the H + 1 latents of the policy loss
        self.rho = torch.tensor([cfg.rho**t for t in range(cfg.horizon + 1)], device=self.device)
        #: seconds the first compiled planning step took (``compile``), compilation included
        self.compile_seconds: float | None = None
        #: seconds the first calls of the compiled update's two parts took (``compile_update``)
        self.update_compile_seconds: float | None = None
        self._score = self._estimate_value
        if cfg.compile:
            self._score = self._compiled(
                self._score, "_score", "compile", "planner", "compile_seconds"
            )
            fuse_activations(self.model)
        if cfg.compile_update:
            for part in ("_model_losses", "_pi_losses"):
                fn = self._compiled(
                    getattr(self, part), part, "compile_update", "update", "update_compile_seconds"
                )
                setattr(self, part, fn)

    @staticmethod
    def describe_device(cfg: Demo3Config) -> str:
        """``cuda (NVIDIA H100 ...)`` or ``cpu (N threads)``, for logs."""
        return describe_device(resolve_device(cfg.device))

    # ------------------------------------------------------------------ helpers
    def _autocast(self) -> contextlib.AbstractContextManager:
        if not self.autocast:
            return contextlib.nullcontext()
        return torch.autocast(self.device.type, dtype=torch.bfloat16)

    def _to_torch(self, obs: Mapping[str, np.ndarray], batch_dims: int) -> dict[str, torch.Tensor]:
        out = {}
        for key in self.obs_keys:
            x = torch.as_tensor(np.asarray(obs[key]), device=self.device)
            out[key] = x if batch_dims else x.unsqueeze(0)
        return out

    def observe(self, obs: Mapping[str, np.ndarray]) -> None:
        """Fold a batch of observations (``(T, ...)`` per key) into the statistics that the
        discriminators' own encoder standardises its vector inputs with (``disc_input="obs"``;
        a no-op otherwise)."""
        if self.model.disc_encoder is not None:
            self.model.disc_encoder.update_normalizer(
                {k: obs[k] for k in self.model.disc_encoder.vector_keys}
            )

    def freeze_bc_policy(self) -> None:
        """Keep a frozen copy of the current encoder + policy: phase 2's BC actor."""
        self.bc_model = copy.deepcopy(self.model).eval().requires_grad_(False)

    # ------------------------------------------------------------------ acting
    @torch.no_grad()
    def act(
        self,
        obs: Mapping[str, np.ndarray],
        *,
        t0: bool = False,
        eval_mode: bool = False,
        plan: bool = True,
        use_bc: bool = False,
    ) -> np.ndarray:
        """One action for one observation: MPPI (``plan``), the policy prior, or the frozen
        BC policy (``use_bc``). ``t0`` marks an episode's first step (no warm start)."""
        batch = {key: np.asarray(obs[key])[None] for key in self.obs_keys}
        t = np.zeros(1, dtype=np.int64) if t0 else np.ones(1, dtype=np.int64)
        return self.act_batch(batch, t, eval_mode=eval_mode, plan=plan, use_bc=use_bc)[0]

    @torch.no_grad()
    def act_batch(
        self,
        obs: Mapping[str, np.ndarray],
        t: np.ndarray,
        *,
        eval_mode: bool = False,
        plan: bool = True,
        use_bc: bool = False,
    ) -> np.ndarray:
        """:meth:`act` for a batch: ``obs`` stacked key by key (``(E, ...)``), ``t`` each
        row's step in its episode (0: no warm start), actions ``(E, A)``. MPPI searches for
        all rows in one batch, each row warm-started from its own last plan
        (:func:`stagegym.episodes.run_episodes_side_by_side` is the loop that calls it)."""
        model = self.bc_model if use_bc and self.bc_model is not None else self.model
        fresh = np.asarray(t) == 0
        if (
            use_bc
            or not plan
            or (self._prev_mean is not None and self._prev_mean.shape[1] != len(fresh))
        ):
            # the warm start shifts the last plan by one step: only valid right after one
            self._prev_mean = None
        model.eval()
        with self._autocast():
            z = model.encode(self._to_torch(obs, 1))
            if use_bc or not plan:
                out, _ = model.policy(z, deterministic=eval_mode or use_bc)
            else:
                anchor = None
                if self.cfg.mppi_bc_anchor and self.bc_model is not None:
                    bc_z = self.bc_model.encode(self._to_torch(obs, 1))
                    anchor = self.bc_model.policy(bc_z, deterministic=True)[0].float()
                warm = None
                if self._prev_mean is not None and not fresh.all():
                    warm = (self._prev_mean, torch.as_tensor(~fresh, device=self.device))
                out, self._prev_mean = self._plan(z, eval_mode=eval_mode, anchor=anchor, warm=warm)
        self.model.train()
        return out.float().clamp(-1, 1).cpu().numpy()

    def _compiled(self, fn: Any, attr: str, flag: str, what: str, timer: str) -> Any:
        """``fn`` (held in the attribute ``attr``) through ``torch.compile``, its first call
        (the compilation) timed and added to the attribute ``timer``. Where compiling fails,
        now or at a later recompilation, a :class:`RunWarning` naming the config ``flag``
        and ``what`` was compiled (``planner``, ``update``), and ``fn`` itself from then on.
        Random ops run eager's kernels: the same draws as eager."""
        compiled = torch.compile(fn, dynamic=False, options={"fallback_random": True})
        first = True

        def call(*args: Any) -> Any:
            nonlocal first
            start = time.perf_counter()
            try:
                out = compiled(*args)
            except (RuntimeError, OSError) as exc:  # no C++ compiler, a kernel it cannot build
                reason = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
                warnings.warn(
                    f"{flag}: torch.compile of the {what} failed ({reason}); "
                    f"{_DOING[what]} eagerly ({flag}=false skips the attempt)",
                    RunWarning,
                    stacklevel=2,
                )
                setattr(self, attr, fn)
                return fn(*args)
            if first:
                first = False
                seconds = time.perf_counter() - start
                setattr(self, timer, (getattr(self, timer) or 0.0) + seconds)
            return out

        return call

    def _estimate_value(self, z: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        value = torch.zeros(z.shape[0], 1, device=z.device)
        discount = 1.0
        for t in range(actions.shape[0]):
            value = value + discount * self.model.reward_value(z, actions[t]).float()
            z = self.model.next(z, actions[t])
            discount *= self.discount
        action, _ = self.model.policy(z)
        if self.cfg.mppi_pessimism:
            # the most pessimistic ensemble member: members disagree on actions unlike the
            # data, so the planner does not chase values the model merely extrapolated
            q = self.model.Q_value(z, action, reduce="min", count=self.cfg.mppi_pessimism_members)
        else:
            q = self.model.Q_value(z, action)
        return value + discount * q.float()

    def _prior_rollouts(self, z: torch.Tensor, samples: int, mean_row: bool) -> torch.Tensor:
        """Actions ``(H, E, rows, A)`` of the policy prior along the model's rollouts from
        each row of ``z`` ``(E, L)``: ``samples`` sampled trajectories, after them
        (``mean_row``) the prior's mean-action trajectory, all in one batch."""
        rows = samples + int(mean_row)
        num_envs = z.shape[0]
        actions = torch.empty(self.cfg.horizon, num_envs * rows, self.action_dim,
                              device=self.device)  # fmt: skip
        zp = z.repeat_interleave(rows, 0)
        is_mean_row = (torch.arange(num_envs * rows, device=self.device) % rows >= samples)[:, None]
        for t in range(self.cfg.horizon):
            action, info = self.model.policy(zp)
            if mean_row:
                action = torch.where(is_mean_row, info["mean"], action)
            actions[t] = action
            if t < self.cfg.horizon - 1:
                zp = self.model.next(zp, actions[t])
        return actions.view(self.cfg.horizon, num_envs, rows, self.action_dim)

    def _plan(
        self,
        z: torch.Tensor,
        *,
        eval_mode: bool,
        anchor: torch.Tensor | None = None,
        warm: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """MPPI from each row of ``z`` ``(E, L)``, all rows' samples scored in one batch.
        ``anchor`` ``(E, A)``: first actions to centre on; ``warm``: the last plans ``(H, E,
        A)`` and the rows ``(E,)`` that continue them. Returns the actions ``(E, A)`` and
        the plans ``(H, E, A)`` for the next step's warm start."""
        cfg, horizon, adim = self.cfg, self.cfg.horizon, self.action_dim
        num_envs, samples, n_pi = z.shape[0], cfg.num_samples, cfg.num_pi_trajs
        if n_pi > 0 or cfg.mppi_prior_init:
            rollouts = self._prior_rollouts(z, n_pi, cfg.mppi_prior_init)
            pi_actions = rollouts[:, :, :n_pi]
        z = z.repeat_interleave(samples, 0)
        mean = torch.zeros(horizon, num_envs, adim, device=self.device)
        std = torch.full((horizon, num_envs, adim), cfg.max_std, device=self.device)
        if cfg.mppi_prior_init:
            # search near the prior's trajectory (continuing the last plan where there is
            # one), not around 0 with std 2: far-off samples are what the model overrates
            mean = rollouts[:, :, -1].clone()
            std.fill_(cfg.mppi_prior_std)
        if anchor is not None:  # the frozen BC policy's action on the real observation
            mean[0] = anchor
        elif warm is not None:
            last, continues = warm
            mean[:-1] = torch.where(continues[:, None], last[1:], mean[:-1])
        actions = torch.empty(horizon, num_envs, samples, adim, device=self.device)
        if n_pi > 0:
            actions[:, :, :n_pi] = pi_actions
        rows = torch.arange(num_envs, device=self.device)[:, None]
        for _ in range(cfg.iterations):
            noise = torch.randn(horizon, num_envs, samples - n_pi, adim, device=self.device)
            actions[:, :, n_pi:] = (mean.unsqueeze(2) + std.unsqueeze(2) * noise).clamp(-1, 1)
            flat = actions.view(horizon, num_envs * samples, adim)
            value = self._score(z, flat).nan_to_num(0.0).view(num_envs, samples)
            elite_idx = torch.topk(value, cfg.num_elites, dim=1).indices
            elite_value, elite_actions = value[rows, elite_idx], actions[:, rows, elite_idx]
            score = torch.exp(cfg.temperature * (elite_value - elite_value.max(1, True).values))
            score = score / score.sum(1, True)
            mean = (score[None, :, :, None] * elite_actions).sum(2)
            var = (score[None, :, :, None] * (elite_actions - mean.unsqueeze(2)) ** 2).sum(2)
            std = var.sqrt().clamp(cfg.min_std, cfg.max_std)
        if eval_mode and cfg.mppi_eval_mean:
            # the score-weighted mean: with a model that cannot rank the elites yet this is
            # the search's centre (the prior), not one elite drawn at random
            return mean[0].clamp(-1, 1), mean
        choice = torch.multinomial(score, 1)[:, 0]
        action = elite_actions[0, rows[:, 0], choice]
        if not eval_mode:
            action = action + std[0] * torch.randn(num_envs, adim, device=self.device)
        return action.clamp(-1, 1), mean

    # ------------------------------------------------------------------ learning
    def _batch(self, batch: Mapping[str, np.ndarray]) -> dict[str, torch.Tensor]:
        """Batch-first numpy slices -> time-major tensors on the device."""
        out = {}
        keys = (*self.obs_keys, "action", "reward", "stage_label", "stage_target")
        for key in (k for k in keys if k in batch):
            x = torch.as_tensor(np.asarray(batch[key]), device=self.device)
            out[key] = x.transpose(0, 1).contiguous()
        if "stage_before" in batch:
            out["stage_before"] = torch.as_tensor(batch["stage_before"], device=self.device)
        return out

    def bc_update(self, batch: Mapping[str, np.ndarray]) -> dict[str, float]:
        """One phase-1 step: ``-log pi(a | h(o))`` on demo transitions."""
        data = self._batch(batch)
        obs0 = {k: data[k][0] for k in self.obs_keys}
        with self._autocast():
            z = self.model.encode(obs0)
        demo_action = data["action"][0].float()
        if self.cfg.bc_loss == "mse":
            mean = self.model.policy(z.float(), deterministic=True)[0]
            loss = F.mse_loss(mean, demo_action)
        else:
            loss = -self.model.log_prob_of(z.float(), demo_action, self.cfg.bc_min_log_std).mean()
        self.bc_optim.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(
            [*self.model.encoders.parameters(), *self.model.pi.parameters()],
            self.cfg.grad_clip_norm,
        )
        self.bc_optim.step()
        return {"bc/loss": float(loss.detach())}

    def _encode_both(
        self, slices: Mapping[str, torch.Tensor], states: Mapping[str, torch.Tensor]
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The latents of ``slices`` (``(H, B, ...)``) and of ``states`` (``(n, ...)``) from one
        encoder call on their rows together (rows are encoded independently)."""
        key = next(iter(slices))
        lead, n = slices[key].shape[:2], states[key].shape[0]
        rows = {k: torch.cat([v.flatten(0, 1), states[k]]) for k, v in slices.items()}
        z = self.model.encode(rows)
        return z[:-n].reshape(*lead, -1), z[-n:]

    def update(
        self,
        batch: Mapping[str, np.ndarray],
        *,
        num_demo: int = 0,
        disc_batch: Mapping[str, np.ndarray] | None = None,
    ) -> dict[str, float]:
        """One world-model + policy step on a batch of ``horizon``-step slices.

        ``num_demo``: the batch's first rows that are demo slices (the policy prior's BC
        term, ``pi_bc_coef``). ``disc_batch``: class-balanced discriminator examples
        (:func:`demo3_agent.buffer.sample_stage_states`); without it the discriminators
        train on the reached states of ``batch``."""
        cfg, m = self.cfg, self.model
        data = self._batch(batch)
        disc = self._disc_batch(disc_batch) if cfg.learned_reward and disc_batch else {}
        # before the gate, random discriminators would only add noise to the targets; a
        # tensor, so that a compiled update is one graph on both sides of it
        gated = torch.tensor(
            bool(cfg.learned_reward and self.disc_updates >= cfg.disc_gate), device=self.device
        )

        # the world model, the discriminators and the encoder; no loss here trains the prior
        m.pi.requires_grad_(False)
        losses = self._model_losses(data, disc, num_demo, gated)
        m.pi.requires_grad_(True)
        grad_norm = self._model_step(losses["total_loss"])
        if cfg.learned_reward:
            self.disc_updates += 1

        # the policy prior and the target Q
        action = data["action"].float()
        demo_action = action[:, :num_demo] if num_demo and cfg.pi_bc_coef > 0 else None
        m.Qs.requires_grad_(False)
        pi_losses = self._pi_losses(losses["zs"], demo_action)
        m.Qs.requires_grad_(True)
        self.pi_optim.zero_grad(set_to_none=True)
        pi_losses["pi_loss"].backward()
        torch.nn.utils.clip_grad_norm_(m.pi.parameters(), cfg.grad_clip_norm)
        self.pi_optim.step()
        m.soft_update_target()

        # the log's columns in a fixed order: the learned reward's, the prior's, the model's
        horizon = action.shape[0]
        per_step = ("consistency_loss", "reward_loss", "value_loss")
        first = ("disc_loss", "learned_reward", "encoder_bc_loss")
        model = {k: v.detach() / horizon if k in per_step else v.detach()
                 for k, v in losses.items() if k != "zs"}  # fmt: skip
        values = {**{k: model.pop(k) for k in first if k in model}, **pi_losses,
                  "pi_scale": self.scale.value, **model, "grad_norm": grad_norm}  # fmt: skip
        return {f"train/{k}": float(v.detach()) for k, v in values.items()}

    def _disc_batch(self, disc_batch: Mapping[str, Any]) -> dict[str, Any]:
        """A discriminator batch's arrays (observations, stages, targets and, when sampled
        with them, the successors) as tensors on the device."""

        def tensor(value: Any) -> torch.Tensor:
            x = torch.as_tensor(np.asarray(value), device=self.device)
            if self.cfg.compile_update:
                # its size follows the stage classes present: one compiled graph for all
                torch._dynamo.maybe_mark_dynamic(x, 0)
            return x

        return {
            key: {k: tensor(v) for k, v in value.items()} if isinstance(value, Mapping)
            else tensor(value)
            for key, value in disc_batch.items()
        }  # fmt: skip

    def _model_losses(
        self,
        data: Mapping[str, torch.Tensor],
        disc: Mapping[str, Any],
        num_demo: int,
        gated: torch.Tensor,
    ) -> dict[str, torch.Tensor]:
        """The world model's weighted total loss and its parts, and the rollout's latents
        ``zs`` (detached, for the policy loss); compiled with the update."""
        cfg = self.cfg
        horizon = data["action"].shape[0]
        obs = {k: data[k] for k in self.obs_keys}
        next_obs = {k: v[1:] for k, v in obs.items()}
        action, stage = data["action"].float(), data["reward"].float()
        disc_obs = {k: disc[k] for k in self.obs_keys} if disc else {}

        # latents and targets
        z0, next_z, disc_z = self._encode(obs, next_obs, disc_obs)
        out: dict[str, torch.Tensor] = {}
        if cfg.learned_reward:
            disc_loss, reward = self._learned_reward(
                data, disc, disc_obs, disc_z, z0, next_z, next_obs, gated
            )
            out["disc_loss"] = disc_loss
            out["learned_reward"] = (reward - stage).abs().mean()
        else:
            disc_loss, reward = torch.zeros((), device=self.device), stage
        td_target = self._td_target(next_z, reward)

        # the model's rollout and its losses
        zs, consistency = self._latent_rollout(z0, action, next_z)
        reward_loss, value_loss = self._prediction_losses(zs, action, reward, td_target)
        total = (
            cfg.consistency_coef * consistency
            + cfg.reward_coef * reward_loss
            + cfg.value_coef * value_loss
        ) / horizon + disc_loss
        if num_demo and cfg.pi_bc_coef > 0 and cfg.pi_bc_encoder:
            encoder_bc = self._encoder_bc_loss(z0[:num_demo], action[0, :num_demo])
            total = total + cfg.pi_bc_coef * encoder_bc
            out["encoder_bc_loss"] = encoder_bc
        out.update({
            "consistency_loss": consistency, "reward_loss": reward_loss,
            "value_loss": value_loss, "total_loss": total,
            "zs": torch.stack(zs).detach(),
        })  # fmt: skip
        return out

    def _encode(
        self,
        obs: Mapping[str, torch.Tensor],
        next_obs: Mapping[str, torch.Tensor],
        disc_obs: Mapping[str, torch.Tensor],
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """``z0``, the latents of the slices' first observations (trained); ``next_z``, of
        the reached ones (the targets, detached); ``disc_z``, the latents the discriminators
        read where they read latents and are not encoded in :meth:`_learned_reward`."""
        cfg, m = self.cfg, self.model
        latent_disc = cfg.learned_reward and cfg.disc_input == "latent"
        with self._autocast():
            if latent_disc and not disc_obs:
                # the discriminators' loss trains the encoder on the reached states too
                z_all = m.encode(obs)
                next_z = z_all[1:].detach()
                disc_z = z_all[1:].float() if cfg.disc_encoder_grad else next_z.float()
                return z_all[0], next_z, disc_z
            z0 = m.encode({k: v[0] for k, v in obs.items()})
            with torch.no_grad():
                if latent_disc and disc_obs and not cfg.disc_encoder_grad:
                    # one encoder pass for both no-grad batches: half the calls
                    next_z, disc_z = self._encode_both(next_obs, disc_obs)
                    return z0, next_z, disc_z.float()
                return z0, m.encode(next_obs), None

    @torch.no_grad()
    def _td_target(self, next_z: torch.Tensor, reward: torch.Tensor) -> torch.Tensor:
        """``r + gamma min Q_target(z', pi(z'))`` of the reached latents, ``(H, B, 1)``."""
        m = self.model
        with self._autocast():
            next_action, _ = m.policy(next_z)
            return (
                reward.unsqueeze(-1)
                + self.discount * m.Q_value(next_z, next_action, target=True, reduce="min").float()
            )

    def _latent_rollout(
        self, z0: torch.Tensor, action: torch.Tensor, next_z: torch.Tensor
    ) -> tuple[list[torch.Tensor], torch.Tensor]:
        """The model's ``H + 1`` latents from ``z0`` under the batch's actions, and their
        consistency loss against the encoded ``next_z`` (weighted by ``rho``)."""
        rho = self.rho[: action.shape[0]]
        with self._autocast():
            zs, z = [z0], z0
            consistency = torch.zeros((), device=self.device)
            for t in range(action.shape[0]):
                z = self.model.next(z, action[t])
                consistency = consistency + rho[t] * F.mse_loss(z.float(), next_z[t].float())
                zs.append(z)
        return zs, consistency

    def _prediction_losses(
        self,
        zs: list[torch.Tensor],
        action: torch.Tensor,
        reward: torch.Tensor,
        td_target: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The reward and value losses (two-hot cross-entropy, weighted by ``rho``) of the
        rollout's latents against ``reward`` and ``td_target``."""
        cfg, m = self.cfg, self.model
        rho = self.rho[: action.shape[0]]
        with self._autocast():
            z_seq = torch.stack(zs[:-1])
            reward_logits = m.reward_logits(z_seq, action).float()
            q_logits = m.Q(z_seq, action).float()
        reward_loss = (soft_ce(reward_logits, reward.unsqueeze(-1), cfg.vmin, cfg.vmax)
                       .squeeze(-1).mean(-1) * rho).sum()  # fmt: skip
        value_loss = (
            soft_ce(
                q_logits, td_target.unsqueeze(0).expand(cfg.num_q, -1, -1, -1), cfg.vmin, cfg.vmax
            )
            .squeeze(-1)
            .mean((0, -1))
            * rho
        ).sum()
        return reward_loss, value_loss

    def _encoder_bc_loss(self, z_demo: torch.Tensor, demo_action: torch.Tensor) -> torch.Tensor:
        """Squared error of the prior's mean action on the demo rows' latents, a loss of the
        encoder only: the world-model losses alone rewrite the BC-trained encoder within a
        few hundred updates (the prior's weights take no gradient here: the caller freezes them)."""
        with self._autocast():
            demo_mean = self.model.policy(z_demo, deterministic=True)[0].float()
        return F.mse_loss(demo_mean, demo_action)

    def _model_step(self, loss: torch.Tensor) -> torch.Tensor:
        """Backpropagate ``loss``, clip and step the world model's optimiser; returns the
        gradient norm before clipping."""
        self.optim.zero_grad(set_to_none=True)
        loss.backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(
            [p for g in self.optim.param_groups for p in g["params"]], self.cfg.grad_clip_norm
        )
        self.optim.step()
        return grad_norm

    def _learned_reward(
        self,
        data: Mapping[str, torch.Tensor],
        disc_batch: Mapping[str, Any],
        disc_obs: Mapping[str, torch.Tensor],
        disc_z: torch.Tensor | None,
        z0: torch.Tensor,
        next_z: torch.Tensor,
        next_obs: Mapping[str, torch.Tensor],
        gated: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The discriminators' loss and the reward targets of the reached states,
        ``r + beta tanh(delta_r)`` or with ``term_shaping="potential"`` that term's change
        (the stage reward alone until ``gated``, a boolean tensor: ``disc_gate`` updates have
        run), the term scored by the discriminators' copy that lags them at ``term_tau``.

        The discriminators train on ``disc_batch`` (class-balanced examples) where there is
        one, else on the batch's reached states; they read the observations or, with
        ``disc_input="latent"``, the latents (``disc_z``, encoded here when the loss trains
        the encoder)."""
        cfg, m = self.cfg, self.model
        stage = data["reward"].long()
        if disc_batch:
            disc_stage, disc_target = disc_batch["stage"].long(), disc_batch["target"]
            if cfg.disc_bootstrap:
                disc_target = self._bootstrapped(disc_stage, disc_target, disc_batch)
            if cfg.disc_input == "latent" and cfg.disc_encoder_grad:
                with self._autocast():
                    disc_z = m.encode(disc_obs).float()
            # two passes: one over both batches would backpropagate through the reward's rows
            disc_loss = m.disc_loss(disc_stage, disc_target, disc_z, disc_obs)
            logits = m.term_logits(stage, next_z, next_obs)
        else:
            progress = cfg.disc_target == "progress"
            disc_target = data["stage_target"] if progress else data["stage_label"].long()
            disc_loss, logits = m.disc_loss_and_logits(stage, disc_target, disc_z, next_obs)
            if m.term_discriminators is not None:
                logits = m.term_logits(stage, next_z, next_obs)
        if cfg.term_shaping == "potential":
            stage_before, logits_before = self._logits_before(data, z0, next_z)
            target_reward = potential_shaped_reward(
                stage_before, logits_before, stage, logits, self.num_stages, cfg.beta,
                self.discount,
            )  # fmt: skip
        else:
            target_reward = dense_reward(data["reward"].float(), logits, self.num_stages,
                                         cfg.beta)  # fmt: skip
        return disc_loss, torch.where(gated, target_reward, data["reward"].float())

    @torch.no_grad()
    def _logits_before(
        self, data: Mapping[str, torch.Tensor], z0: torch.Tensor, next_z: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The stages ``(H, B)`` of the states each step leaves and their discriminator
        logits: the slices' observations ``0..H-1`` (latents: ``z0``, then ``next_z``'s)."""
        m, stage = self.model, data["reward"].long()
        stage_before = torch.cat([data["stage_before"].long()[None], stage[:-1]])
        obs_before = {k: data[k][:-1] for k in self.obs_keys}
        z_before = None
        if m.disc_encoder is None:
            z_before = torch.cat([z0.detach()[None], next_z[:-1]]).float()
        return stage_before, m.term_logits(stage_before, z_before, obs_before)

    def _bootstrapped(
        self, stage: torch.Tensor, stored: torch.Tensor, disc_batch: Mapping[str, Any]
    ) -> torch.Tensor:
        """:func:`~stagegym.reward.discriminators.bootstrapped_targets` of a discriminator
        batch sampled with its successors, read from the slowly updated discriminators."""
        m = self.model
        next_obs = {k: disc_batch["next_obs"][k] for k in self.obs_keys}
        next_z = None
        if m.disc_encoder is None:
            with torch.no_grad(), self._autocast():
                next_z = m.encode(next_obs).float()
        return bootstrapped_targets(
            stage,
            disc_batch["next_stage"].long(),
            disc_batch["continues"],
            stored,
            m.disc_target_probability(stage, next_z, next_obs),
            self.cfg.disc_progress_discount,
        )

    def _pi_losses(
        self, zs: torch.Tensor, demo_action: torch.Tensor | None = None
    ) -> dict[str, torch.Tensor]:
        """The policy prior's loss, scaled Q (+ entropy) along the model rollout ``zs``
        ``(H + 1, B, L)`` (the Q ensemble frozen by the caller); with ``demo_action``
        ``(H, D, A)`` also the pull of the prior's mean towards the demo actions of the
        batch's first ``D`` rows (``pi_bc_coef``). Updates the Q scale."""
        m, cfg = self.model, self.cfg
        with self._autocast():
            action, info = m.policy(zs)
            q = m.Q_value(zs, action).float()
        self.scale.update(q[0])
        q = self.scale(q)
        rho = self.rho[: zs.shape[0]]
        loss = ((cfg.entropy_coef * info["log_prob"].float() - q).mean((1, 2)) * rho).mean()
        out = {}
        if demo_action is not None:
            horizon, num_demo = demo_action.shape[:2]
            error = (info["mean"][:horizon, :num_demo].float() - demo_action).pow(2).mean((1, 2))
            bc = (error * rho[:horizon]).sum() / rho[:horizon].sum()
            loss = loss + cfg.pi_bc_coef * bc
            out["pi_bc_loss"] = bc
        out["pi_loss"] = loss
        return out

    @torch.no_grad()
    def _stage_logits(
        self, obs: Mapping[str, np.ndarray], stage: np.ndarray
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The stages as a tensor and ``delta_r(h(o))`` of a batch of observations."""
        self.model.eval()
        obs_t = self._to_torch(obs, 1)
        stage_t = torch.as_tensor(stage, device=self.device).long()
        z = None
        if self.model.disc_encoder is None:
            with self._autocast():
                z = self.model.encode(obs_t).float()
        logits = self.model.term_logits(stage_t, z, obs_t)
        self.model.train()
        return stage_t, logits

    def learned_reward(self, obs: Mapping[str, np.ndarray], stage: np.ndarray) -> np.ndarray:
        """The dense reward ``r + beta tanh(delta_r(h(o)))`` of a batch of observations
        (for plots): ``obs`` values ``(T, ...)``, ``stage`` ``(T,)``."""
        stage_t, logits = self._stage_logits(obs, stage)
        return dense_reward(stage_t.float(), logits, self.num_stages, self.cfg.beta).cpu().numpy()

    def learned_term(self, obs: Mapping[str, np.ndarray], stage: np.ndarray) -> np.ndarray:
        """``tanh(delta_r(h(o)))``, the learned term before its ``beta`` (0 at the last stage),
        of a batch of observations: ``obs`` values ``(T, ...)``, ``stage`` ``(T,)``."""
        return torch.tanh(self._stage_logits(obs, stage)[1]).cpu().numpy()

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict[str, Any]:
        return {
            "model": self.model.state_dict(),
            "bc_model": None if self.bc_model is None else self.bc_model.state_dict(),
            "optim": self.optim.state_dict(),
            "pi_optim": self.pi_optim.state_dict(),
            "bc_optim": self.bc_optim.state_dict(),
            "scale": self.scale.value.cpu(),
            "disc_updates": self.disc_updates,
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.model.load_state_dict(state["model"])
        if state.get("bc_model") is not None:
            self.freeze_bc_policy()
            assert self.bc_model is not None
            self.bc_model.load_state_dict(state["bc_model"])
        self.optim.load_state_dict(state["optim"])
        self.pi_optim.load_state_dict(state["pi_optim"])
        self.bc_optim.load_state_dict(state["bc_optim"])
        self.scale.value = state["scale"].to(self.device)
        self.disc_updates = int(state["disc_updates"])
