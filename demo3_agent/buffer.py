"""Episode replay buffers: the online replay and the demonstrations, one class for both.

Episodes are kept whole (images uint8), labelled with their maximum stage labels when added,
and sampled as fixed-length slices in the layout of :meth:`stagegym.demos.DemoDataset.sample`
(batch first: obs keys ``(B, H + 1, ...)``), with the agent's own singular names: ``action``
``(B, H, A)``, ``reward`` and ``stage_label`` ``(B, H)``. Finished episodes can be written
to a folder one file each (atomically), so an interrupted run resumes with every finished
episode.

Example:
    >>> import numpy as np
    >>> buf = EpisodeBuffer(capacity=1000, seed=0)
    >>> buf.add({"obs": {"proprio": np.zeros((11, 2), np.float32)},
    ...          "action": np.zeros((10, 1), np.float32), "reward": np.r_[np.zeros(9), 1.0]})
    >>> batch = buf.sample(4, horizon=3)
    >>> batch["proprio"].shape, batch["action"].shape, batch["stage_label"][0].tolist()
    ((4, 4, 2), (4, 3, 1), [1.0, 1.0, 1.0])
"""

from __future__ import annotations

import io
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from stagegym.atomic import atomic_open
from stagegym.checkpoints import reading
from stagegym.reward import max_stage_labels, stage_targets, steps_to_next_stage
from stagegym.sampling import draw_from_pools, sample_slices

__all__ = ["EpisodeBuffer", "sample_stage_states"]


class EpisodeBuffer:
    """Whole episodes in memory, FIFO beyond ``capacity`` transitions.

    ``disc_window``: for the class-balanced discriminator examples
    (:func:`sample_stage_states`), a state is a positive of its stage only within this many
    steps before its episode passes the stage, and a negative otherwise (0: every state of an
    episode that later passes the stage is a positive, the paper's labels). ``disc_target``
    and ``disc_discount``: the positives' training targets
    (:func:`stagegym.reward.stage_targets`); negatives' are 0.
    """

    def __init__(
        self,
        capacity: int,
        seed: int | None = None,
        keys: Sequence[str] | None = None,
        disc_window: int = 0,
        disc_target: str = "max_stage",
        disc_discount: float = 0.9,
    ):
        if int(disc_window) < 0:
            raise ValueError(f"disc_window must be >= 0, got {disc_window}")
        self.capacity = int(capacity)
        self.disc_window = int(disc_window)
        self.disc_target, self.disc_discount = disc_target, float(disc_discount)
        self.keys = None if keys is None else list(keys)
        self._episodes: list[dict[str, Any]] = []
        self._steps = 0
        self._rng = np.random.default_rng(seed)
        self._stage_index: dict[tuple[int, bool], np.ndarray] | None = None

    def __len__(self) -> int:
        return len(self._episodes)

    @property
    def num_steps(self) -> int:
        return self._steps

    def add(self, episode: Mapping[str, Any], negatives: bool = True) -> None:
        """Add ``{"obs": {key: (T+1, ...)}, "action": (T, A), "reward": (T,)}``.

        ``negatives=False``: the states of the episode's segments that never pass their stage
        are no discriminator examples (:func:`sample_stage_states`); the episode's slices
        (:meth:`sample`) are unchanged.

        Example:
            >>> buffer = EpisodeBuffer(100)
            >>> episode = {"obs": {"x": np.zeros((4, 1))}, "action": np.zeros((3, 1)),
            ...            "reward": [0, 1, 1]}
            >>> buffer.add(episode, negatives=False)
            >>> sorted(buffer._stage_examples())
            [(0, True)]
        """
        obs = {
            k: np.asarray(v)
            for k, v in episode["obs"].items()
            if self.keys is None or k in self.keys
        }
        action = np.asarray(episode["action"], np.float32)
        reward = np.asarray(episode["reward"], np.float32)
        steps = len(action)
        if reward.shape != (steps,) or any(len(v) != steps + 1 for v in obs.values()):
            raise ValueError(
                f"episode arrays disagree: {steps} actions, rewards {reward.shape}, "
                f"obs rows {[len(v) for v in obs.values()]} (expected T+1)"
            )
        label = max_stage_labels(reward).astype(np.float32)
        stage, positive = reward.astype(np.int64), label > reward
        if self.disc_window:
            positive &= steps_to_next_stage(reward) <= self.disc_window
        target = stage_targets(reward, self.disc_target, self.disc_discount) * positive
        stage_steps = {
            (int(k), bool(p)): np.flatnonzero((stage == k) & (positive == p))
            for k, p in set(zip(stage.tolist(), positive.tolist(), strict=True))
            if p or negatives
        }
        item = {"obs": obs, "action": action, "reward": reward, "stage_label": label,
                "stage_target": target, "stage_steps": stage_steps}  # fmt: skip
        self._episodes.append(item)
        self._steps += steps
        self._stage_index = None
        while self._steps > self.capacity and len(self._episodes) > 1:
            self._steps -= len(self._episodes.pop(0)["action"])

    def extend(self, episodes: Iterable[Mapping[str, Any]]) -> None:
        for episode in episodes:
            self.add(episode)

    def sample(self, batch_size: int, horizon: int) -> dict[str, np.ndarray]:
        """``batch_size`` slices of ``horizon`` steps, uniform over all valid slices."""
        lengths = np.array([len(e["action"]) for e in self._episodes])
        which, starts = sample_slices(lengths, batch_size, horizon, self._rng)
        first = self._episodes[0]
        out: dict[str, np.ndarray] = {}
        for key in first["obs"]:
            out[key] = np.stack(
                [
                    self._episodes[e]["obs"][key][s : s + horizon + 1]
                    for e, s in zip(which, starts, strict=True)
                ]
            )
        for key in ("action", "reward", "stage_label", "stage_target"):
            out[key] = np.stack(
                [
                    self._episodes[e][key][s : s + horizon]
                    for e, s in zip(which, starts, strict=True)
                ]
            )
        # the stage of each slice's first state: the reward that reached it, 0 at a reset
        out["stage_before"] = np.array(
            [self._episodes[e]["reward"][s - 1] if s else 0.0
             for e, s in zip(which, starts, strict=True)],
            dtype=first["reward"].dtype,
        )  # fmt: skip
        return out

    def _stage_examples(self) -> dict[tuple[int, bool], np.ndarray]:
        """``(stage, positive) -> (n, 2)`` rows of (episode, t) for the state ``obs[t + 1]``
        reached with stage reward ``stage``, positive when the episode later passed it.

        Each episode's own steps per class are found once, when it is added; this only
        joins them (rebuilt after an add, i.e. once per finished episode)."""
        if self._stage_index is None:
            rows: dict[tuple[int, bool], list[np.ndarray]] = {}
            for e, episode in enumerate(self._episodes):
                for key, steps in episode["stage_steps"].items():
                    rows.setdefault(key, []).append(np.stack([np.full(len(steps), e), steps], 1))
            self._stage_index = {k: np.concatenate(v) for k, v in rows.items()}
        return self._stage_index

    # ------------------------------------------------------------------ persistence
    @staticmethod
    def save_episode(folder: str | Path, index: int, episode: Mapping[str, Any]) -> Path:
        """Write one episode to ``folder/episode_<index>.npz`` atomically (a kill mid-write
        leaves a hidden ``.episode_*`` temporary file, see :mod:`stagegym.atomic`)."""
        path = Path(folder) / f"episode_{index:06d}.npz"
        arrays = {f"obs/{k}": v for k, v in episode["obs"].items()}
        # compressed in memory first: numpy leaves its zip writer open when interrupted
        # (Ctrl-C), and that writer, collected after the temporary file is gone, would
        # print an "Exception ignored" traceback
        packed = io.BytesIO()
        np.savez_compressed(packed, action=episode["action"], reward=episode["reward"], **arrays)
        with atomic_open(path, "wb") as f:
            f.write(packed.getbuffer())
        return path

    @staticmethod
    def load_episodes(folder: str | Path, count: int | None = None) -> list[dict[str, Any]]:
        """Every episode written by :meth:`save_episode` (or the first ``count``), in order; a
        missing or unreadable file is a :class:`~stagegym.checkpoints.CheckpointError`
        naming it."""
        folder = Path(folder)
        if count is None:
            paths = sorted(folder.glob("episode_*.npz"))
        else:
            paths = [folder / f"episode_{i:06d}.npz" for i in range(count)]
        episodes = []
        for path in paths:
            with reading(path, "episode file"), np.load(path) as data:
                obs = {k[4:]: data[k] for k in data.files if k.startswith("obs/")}
                episodes.append({"obs": obs, "action": data["action"], "reward": data["reward"]})
        return episodes


def sample_stage_states(
    buffers: Sequence[EpisodeBuffer],
    per_class: int,
    num_stages: int,
    rng: np.random.Generator,
    successors: bool = False,
) -> dict[str, Any]:
    """Class-balanced discriminator examples pooled over ``buffers`` (demos and replay).

    For each stage ``k < num_stages``: ``per_class`` states reached at stage ``k`` in
    episodes that later passed it (positives; with a buffer's ``disc_window``, only the
    states that many steps or fewer before it passed) and ``per_class`` of the others
    (negatives), drawn with replacement; a class with no example is left out. Returns the
    obs keys ``(B, ...)``, ``stage`` ``(B,)``, ``label`` (``True`` for positives) and
    ``target`` (the buffers' discriminator targets of those states); with ``successors``
    also each state's next one in its episode, for bootstrapped targets: ``next_obs`` (a
    dict of the obs keys), ``next_stage`` and ``continues`` (``False`` at an episode's last
    state, whose ``next_obs`` is then the state itself).

    Example:
        >>> import numpy as np
        >>> ok, stuck = EpisodeBuffer(100), EpisodeBuffer(100)
        >>> ok.add({"obs": {"x": np.arange(5.0)[:, None]}, "action": np.zeros((4, 1)),
        ...         "reward": [0, 0, 1, 2]})
        >>> stuck.add({"obs": {"x": -np.arange(5.0)[:, None]}, "action": np.zeros((4, 1)),
        ...            "reward": [0, 0, 0, 0]})
        >>> out = sample_stage_states([ok, stuck], 3, 2, np.random.default_rng(0))
        >>> out["stage"].tolist(), out["label"].tolist()
        ([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0], [True, True, True, False, False, False, True, True, True])
    """  # noqa: E501
    picks, stages, labels = [], [], []
    indexes = [b._stage_examples() for b in buffers]
    for k in range(num_stages):
        for positive in (True, False):
            pools = [(i, ix[(k, positive)]) for i, ix in enumerate(indexes)
                     if len(ix.get((k, positive), ()))]  # fmt: skip
            if not pools:
                continue
            sizes = np.array([len(rows) for _, rows in pools])
            which, offsets = draw_from_pools(sizes, per_class, rng)
            drawn = np.empty((per_class, 3), np.int64)  # (buffer, episode, t) per draw
            for w, (i, rows) in enumerate(pools):
                mine = which == w
                drawn[mine, 0], drawn[mine, 1:] = i, rows[offsets[mine]]
            picks.append(drawn)
            stages.append(np.full(per_class, k, np.float32))
            labels.append(np.full(per_class, positive))
    if not picks:
        return {}
    keys = list(buffers[0]._episodes[0]["obs"]) if len(buffers[0]) else []
    rows = np.concatenate(picks).tolist()  # Python ints index lists faster than numpy's
    episodes = [b._episodes for b in buffers]
    out = {key: np.stack([episodes[i][e]["obs"][key][t + 1] for i, e, t in rows]) for key in keys}
    out["stage"] = np.concatenate(stages)
    out["label"] = np.concatenate(labels)
    out["target"] = np.array([episodes[i][e]["stage_target"][t] for i, e, t in rows], np.float32)
    if successors:
        steps = [len(episodes[i][e]["reward"]) for i, e, _ in rows]
        out["continues"] = np.array([t + 1 < n for (_, _, t), n in zip(rows, steps, strict=True)])
        following = [(i, e, t + 1 if t + 1 < n else t)
                     for (i, e, t), n in zip(rows, steps, strict=True)]  # fmt: skip
        out["next_obs"] = {key: np.stack([episodes[i][e]["obs"][key][t + 1]
                                          for i, e, t in following]) for key in keys}  # fmt: skip
        out["next_stage"] = np.array([episodes[i][e]["reward"][t] for i, e, t in following],
                                     np.float32)  # fmt: skip
    return out
