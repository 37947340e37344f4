"""One demonstration episode in memory: the unit that is recorded, written, read and replayed."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from stagegym.reward.stages import max_stage_labels

__all__ = ["Episode", "stage_labels"]


def stage_labels(rewards: np.ndarray) -> np.ndarray:
    """Maximum stage labels ``s_t = max_{t' >= t} r_{t'}`` of one trajectory (numpy):
    :func:`stagegym.reward.max_stage_labels`, which imports no torch."""
    return max_stage_labels(np.asarray(rewards))


@dataclass
class Episode:
    """An episode of ``T`` steps: ``T + 1`` observations (the reset observation first) and
    ``T`` actions, stage rewards, terminations and truncations. The fields are named as the
    file's datasets (Minari's names), and so are the entries of a batch of slices
    (:meth:`stagegym.demos.DemoDataset.sample`).

    Example:
        >>> import numpy as np
        >>> ep = Episode(
        ...     observations={"proprio": np.zeros((3, 2), np.float32)},
        ...     actions=np.zeros((2, 1), np.float32), rewards=np.array([0.0, 1.0]),
        ...     terminations=np.zeros(2, bool), truncations=np.array([False, True]),
        ...     seed=7, success=True, max_stage=1)
        >>> ep.num_samples, ep.stage_labels().tolist()
        (2, [1.0, 1.0])
    """

    observations: dict[str, np.ndarray]
    """Observation key -> array with ``T + 1`` rows."""
    actions: np.ndarray
    """``(T, A)`` float32."""
    rewards: np.ndarray
    """``(T,)`` rewards as recorded (stage rewards ``r_t`` unless another reward mode)."""
    terminations: np.ndarray
    """``(T,)`` bool."""
    truncations: np.ndarray
    """``(T,)`` bool."""
    seed: int
    """The seed of ``reset(seed=...)`` that started the episode."""
    success: bool
    """Whether the task's success condition held at any step."""
    max_stage: int
    """The highest stage reached (``N`` when successful)."""
    states: np.ndarray | None = None
    """``(T + 1, D)`` float64 simulator states for exact replay, if recorded."""
    index: int = -1
    """Position in its file (``data/demo_<index>``); -1 when not read from a file."""
    attrs: dict[str, object] = field(default_factory=dict)
    """Further per-episode attributes (e.g. ``final_success``)."""

    @property
    def num_samples(self) -> int:
        """T, the number of steps (actions)."""
        return len(self.actions)

    def head(self, steps: int) -> Episode:
        """The first ``steps`` steps as an episode of its own (``steps + 1`` observations);
        for quick previews and tests. ``success``/``max_stage`` are those of the prefix."""
        n = max(0, min(int(steps), self.num_samples))
        rewards = np.asarray(self.rewards)[:n]
        cut = dict(self.attrs)
        cut["head_of"] = self.num_samples
        return Episode(
            observations={k: v[: n + 1] for k, v in self.observations.items()},
            actions=self.actions[:n],
            rewards=rewards,
            terminations=self.terminations[:n],
            truncations=self.truncations[:n],
            seed=self.seed,
            success=self.success and n == self.num_samples,
            max_stage=int(rewards.max(initial=0)) if n < self.num_samples else self.max_stage,
            states=None if self.states is None else self.states[: n + 1],
            index=self.index,
            attrs=cut,
        )

    def stage_labels(self) -> np.ndarray:
        """Maximum stage labels ``s_t = max_{t' >= t} r_{t'}`` of this episode."""
        return stage_labels(self.rewards)

    def check(self, where: str = "episode") -> None:
        """Raise ``ValueError`` naming ``where`` if the array lengths are inconsistent or the
        actions are not real numbers (bool or complex actions would be stored as float32:
        ``True`` as 1.0, a complex number without its imaginary part)."""
        dtype = np.asarray(self.actions).dtype
        if dtype.kind not in "fiu":
            raise ValueError(
                f"{where}: actions have dtype {dtype}; demo files store actions as float32, so "
                "they must be real numbers (not bool or complex)"
            )
        t = self.num_samples
        problems = []
        for name in ("rewards", "terminations", "truncations"):
            n = len(getattr(self, name))
            if n != t:
                problems.append(f"{name} has {n} rows, actions {t}")
        for key, value in self.observations.items():
            if len(value) != t + 1:
                problems.append(f"obs/{key} has {len(value)} rows, expected T+1={t + 1}")
        if self.states is not None and len(self.states) != t + 1:
            problems.append(f"states has {len(self.states)} rows, expected T+1={t + 1}")
        if problems:
            raise ValueError(f"{where}: " + "; ".join(problems))
