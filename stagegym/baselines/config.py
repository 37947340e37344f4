"""The configuration of an SB3 baseline run: one typed dataclass, a docstring per field.

Defaults are what SB3 and the rl-baselines3-zoo use for continuous control, adapted to the
suite's 100-step episodes: SAC with a 1M replay buffer (capped at the run's budget, which
is all it can ever hold), 1,000 random steps (10 episodes) before learning, lr 3e-4, batch
256, ``[256, 256]`` networks; PPO with 2048-step rollouts, 10 epochs of 64-sample
minibatches, GAE 0.95 and clip 0.2. ``method`` names the run in ``results.json``:
``sac``, ``ppo``, ``sac+reward``, ``ppo+reward`` (the ``+reward`` variants learn on the
dense reward of :class:`stagegym.wrappers.DiscriminatorRewardWrapper`), ``sac+demos`` (the
demos in SAC's replay buffer at a fixed share of each batch, RLPD-style:
:class:`stagegym.baselines.buffers.DemoMixReplayBuffer`) and ``sac+demos+reward`` (both).

Example:
    >>> cfg = BaselineConfig(algo="sac", learned_reward=True, task="ToyPickPlace")
    >>> cfg.task, cfg.method, cfg.name
    ('StageGym/ToyPickPlace-v0', 'sac+reward', 'ToyPickPlace-sac+reward-s1')
    >>> BaselineConfig(algo="ppo").algo_batch_size, BaselineConfig(algo="sac").algo_batch_size
    (64, 256)
    >>> BaselineConfig(algo="dqn")
    Traceback (most recent call last):
    ...
    ValueError: algo must be one of ['sac', 'ppo'], got 'dqn'
    >>> BaselineConfig(demos_in_buffer=True, task="ToyPickPlace").name
    'ToyPickPlace-sac+demos-s1'
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from stagegym.dataclass_cli import dataclass_from_dict

__all__ = ["ALGOS", "MIN_IMAGE_SIZE", "BaselineConfig"]

ALGOS = ("sac", "ppo")

#: SB3's NatureCNN (8x8 stride 4, 4x4 stride 2, 3x3 stride 1) needs at least 36 pixels
MIN_IMAGE_SIZE = 36

# per-algorithm defaults for the fields left at None (SB3 / rl-zoo values)
_ALGO_DEFAULTS: dict[str, dict[str, Any]] = {
    "sac": {"batch_size": 256, "net_arch": (256, 256)},
    "ppo": {"batch_size": 64, "net_arch": (64, 64)},
}


@dataclass
class BaselineConfig:
    """Everything an SB3 baseline run depends on; saved as ``config.json`` in the run dir."""

    algo: str = "sac"
    """``sac`` or ``ppo`` (stable-baselines3)."""
    learned_reward: bool = False
    """Learn on the dense reward of ``DiscriminatorRewardWrapper`` (demos + own episodes)
    instead of the sparse stage reward."""
    demos_in_buffer: bool = False
    """SAC: keep the task's demos in a second replay buffer and draw ``demo_ratio`` of every
    SAC batch from it (RLPD's symmetric sampling)."""
    demo_ratio: float = 0.5
    """SAC with ``demos_in_buffer``: fraction of each batch drawn from the demos, in (0, 1)."""
    task: str = "StageGym/PickPlace-v0"
    """Task id or bare name (``MetaWorldAssembly`` or ``StageGym/MetaWorldAssembly-v0``)."""
    seed: int = 1
    """Seeds torch, numpy, SB3, the env resets and the action space."""
    steps: int = 100_000
    """Budget of environment interactions (agent steps)."""
    obs: str = "rgb"
    """``rgb`` (cameras + proprio, CNN per camera) or ``state`` (privileged state vectors, no
    cameras: fast checks)."""
    image_size: int | None = None
    """Image size override in pixels (``None``: the task's; at least 36 for SB3's NatureCNN)."""
    demos: str | None = None
    """Demo source for the learned reward and ``demos_in_buffer``: a file or a task id
    (``None``: the task's shipped demos)."""
    num_demos: int | None = None
    """Use the first ``num_demos`` demos (``None``: the paper's count, else all)."""
    beta: float = 1 / 3
    """Scale of the learned reward term (<= 1/3 so stages never overlap)."""
    learning_rate: float = 3e-4
    """Adam learning rate of every network."""
    batch_size: int | None = None
    """Minibatch size (``None``: 256 for SAC, 64 for PPO)."""
    net_arch: tuple[int, ...] | None = None
    """Hidden layers of the policy and value networks, e.g. ``256,256`` (``None``: 256,256
    for SAC, 64,64 for PPO)."""
    gamma: float = 0.99
    """Discount factor."""
    buffer_size: int = 1_000_000
    """SAC: replay capacity in transitions (capped at ``steps``)."""
    learning_starts: int = 1_000
    """SAC: random-action steps before the first update."""
    tau: float = 0.005
    """SAC: target-network Polyak rate."""
    train_freq: int = 1
    """SAC: env steps between updates."""
    gradient_steps: int = 1
    """SAC: gradient steps per update."""
    ent_coef: str = "auto"
    """Entropy coefficient: SAC takes ``auto``, ``auto_<init>`` or a number; PPO a number
    (``auto``: 0.0)."""
    n_steps: int = 2_048
    """PPO: env steps per rollout (one update after each; at most ``steps``, else refused)."""
    n_epochs: int = 10
    """PPO: passes over each rollout."""
    gae_lambda: float = 0.95
    """PPO: GAE lambda."""
    clip_range: float = 0.2
    """PPO: clipping of the probability ratio."""
    eval_every: int = 10_000
    """Evaluate (and checkpoint) every this many env steps, and at the end of the budget."""
    eval_episodes: int = 10
    """Episodes per evaluation (deterministic policy, fixed seeds)."""
    checkpoint: bool = True
    """Save a resumable checkpoint (model, callback state, reward learner) at every
    evaluation."""
    save_replay_buffer: bool = True
    """SAC: include the replay buffer in the checkpoint (exact resume; large with images)."""
    save_video: bool = True
    """Write an mp4 of the first episode of each evaluation (image observations only)."""
    device: str = "auto"
    """``auto`` (CUDA if available, else CPU), ``cpu``, ``cuda``, ``cuda:1`` ..."""
    threads: int = 1
    """torch CPU threads (0: torch's default); one is fastest for SB3's small networks."""
    keep_freed_memory: bool = True
    """On CPU, let the process reuse the memory it frees
    (:func:`stagegym.devices.keep_freed_memory`)."""
    run_dir: str = "runs"
    """Parent folder of the run directory."""
    run_name: str = ""
    """Run directory name (empty: ``<task>-<method>-s<seed>``)."""

    def __post_init__(self) -> None:
        from stagegym.specs import get_spec

        if self.algo not in ALGOS:
            raise ValueError(f"algo must be one of {list(ALGOS)}, got {self.algo!r}")
        if self.obs not in ("rgb", "state"):
            raise ValueError(f"obs must be 'rgb' or 'state', got {self.obs!r}")
        self.task = get_spec(self.task).id  # UnknownTaskError lists the known ids
        if self.image_size is not None and self.image_size < MIN_IMAGE_SIZE:
            raise ValueError(
                f"image_size={self.image_size}: SB3's NatureCNN needs images of at least "
                f"{MIN_IMAGE_SIZE} px"
            )
        if self.demos_in_buffer and self.algo != "sac":
            raise ValueError(
                f"demos_in_buffer needs algo='sac' (an off-policy replay buffer), got "
                f"algo={self.algo!r}"
            )
        if not 0.0 < self.demo_ratio < 1.0:
            raise ValueError(f"demo_ratio must be in (0, 1), got {self.demo_ratio}")
        if not 0.0 <= self.beta <= 1 / 3 + 1e-9:
            raise ValueError(
                f"beta must be in [0, 1/3] so that stages never overlap, got {self.beta}"
            )
        for name in ("steps", "eval_every", "eval_episodes", "n_steps", "n_epochs"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.algo == "ppo" and self.n_steps > self.steps:
            raise ValueError(
                f"PPO updates once per rollout of n_steps={self.n_steps} env steps, more than "
                f"the budget steps={self.steps}: the run would end without one update. Pass "
                f"--n-steps {self.steps} or less (e.g. --n-steps {max(1, self.steps // 2)}), or "
                "a larger --steps"
            )
        for name in ("num_demos", "batch_size"):
            if getattr(self, name) is not None and getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1 or None, got {getattr(self, name)}")
        if isinstance(self.net_arch, str):  # from the command line: "256,256"
            try:
                self.net_arch = tuple(int(w) for w in self.net_arch.split(",") if w.strip())
            except ValueError:
                raise ValueError(
                    f"net_arch must be layer widths like '256,256', got {self.net_arch!r}"
                ) from None
        if self.net_arch is not None:
            self.net_arch = tuple(int(width) for width in self.net_arch)
        if self.algo == "ppo" and self.ent_coef != "auto":
            try:
                float(self.ent_coef)
            except ValueError:
                raise ValueError(
                    f"ent_coef for PPO must be a number (or 'auto' for 0.0), got {self.ent_coef!r}"
                ) from None

    @property
    def method(self) -> str:
        """The method name in ``results.json``: ``sac``, ``ppo``, ``sac+reward``,
        ``sac+demos``, ``sac+demos+reward``, ..."""
        return (
            self.algo
            + ("+demos" if self.demos_in_buffer else "")
            + ("+reward" if self.learned_reward else "")
        )

    @property
    def name(self) -> str:
        """The run directory's name."""
        task_name = self.task.split("/")[-1].removesuffix("-v0")
        return self.run_name or f"{task_name}-{self.method}-s{self.seed}"

    @property
    def algo_batch_size(self) -> int:
        """``batch_size`` with the algorithm's default filled in."""
        return self.batch_size or _ALGO_DEFAULTS[self.algo]["batch_size"]

    @property
    def algo_net_arch(self) -> list[int]:
        """``net_arch`` with the algorithm's default filled in."""
        return list(self.net_arch or _ALGO_DEFAULTS[self.algo]["net_arch"])

    def to_dict(self) -> dict[str, Any]:
        data = dataclasses.asdict(self)
        if data["net_arch"] is not None:
            data["net_arch"] = list(data["net_arch"])
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> BaselineConfig:
        return dataclass_from_dict(cls, data)
