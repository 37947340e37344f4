"""Demonstrations: the HDF5 format, recording, loading, validation, slice sampling, replay,
generation from scripted experts, and interop with ManiSkill and Minari.

The format is written down in ``stagegym/datasets/README.md``. Typical use:

Example:
    >>> import gymnasium as gym, stagegym
    >>> from stagegym.demos import load
    >>> ds = load("StageGym/ToyPickPlace-v0")  # shipped compact file, rendered on first use
    >>> ds.validate(gym.make("StageGym/ToyPickPlace-v0"))
    >>> episode = ds[0]
    >>> episode.success, episode.observations["rgb_top"].shape
    (True, (101, 64, 64, 3))
"""

from stagegym.demos.dataset import DemoDataset
from stagegym.demos.episode import Episode
from stagegym.demos.format import FORMAT_VERSION
from stagegym.demos.loading import load
from stagegym.demos.recorder import RecordDemos
from stagegym.demos.replay import ReplayResult, cached_render, render_file, replay_episode
from stagegym.demos.writer import DemoWriter
from stagegym.errors import (
    DemoError,
    DemoFormatError,
    DemoMismatchError,
    DemoNotFoundError,
    DemoReplayError,
)

__all__ = [
    "FORMAT_VERSION",
    "DemoDataset",
    "DemoError",
    "DemoFormatError",
    "DemoMismatchError",
    "DemoNotFoundError",
    "DemoReplayError",
    "DemoWriter",
    "Episode",
    "RecordDemos",
    "ReplayResult",
    "cached_render",
    "load",
    "render_file",
    "replay_episode",
]
