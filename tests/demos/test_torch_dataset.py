"""The torch Dataset view of demo slices: length, items, determinism, DataLoader workers."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from stagegym.demos import DemoFormatError, load

torch = pytest.importorskip("torch")
from torch.utils.data import DataLoader  # noqa: E402 - after the importorskip

from stagegym.demos.torch_dataset import SliceDataset  # noqa: E402


class _WhoRead(SliceDataset):
    """Items that also say which process read them and which process opened its file."""

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        item = super().__getitem__(index)
        item["pid"] = torch.tensor(os.getpid())
        item["file_pid"] = torch.tensor(self.demos._file_pid)
        return item


def test_length_counts_every_start_position(toy_file):
    ds = load(toy_file)  # three episodes of 100 steps
    assert len(ds.torch_dataset(horizon=1)) == 300
    assert len(ds.torch_dataset(horizon=4)) == 3 * 97
    assert len(ds.torch_dataset(horizon=100)) == 3
    with pytest.raises(ValueError, match="no episode has 101 steps"):
        ds.torch_dataset(horizon=101)
    with pytest.raises(ValueError, match="horizon must be >= 1"):
        ds.torch_dataset(horizon=0)


def test_items_shapes_dtypes_and_content(toy_file):
    ds = load(toy_file)
    slices = ds.torch_dataset(horizon=4)
    item = slices[97 + 5]  # episode 1, start 5: items go by episode, then start
    assert slices.position(97 + 5) == (1, 5) and slices.position(-1) == (2, 96)
    assert item["rgb_top"].shape == (5, 64, 64, 3) and item["rgb_top"].dtype == torch.uint8
    assert item["proprio"].shape == (5, 5) and item["proprio"].dtype == torch.float32
    assert item["actions"].shape == (4, 3) and item["actions"].dtype == torch.float32
    assert item["rewards"].shape == (4,) and item["rewards"].dtype == torch.float32
    assert item["stage_labels"].shape == (4,)
    assert int(item["episodes"]) == 1 and int(item["starts"]) == 5
    episode = ds[1]
    np.testing.assert_array_equal(item["rgb_hand"].numpy(), episode.observations["rgb_hand"][5:10])
    np.testing.assert_array_equal(item["actions"].numpy(), episode.actions[5:9])
    np.testing.assert_array_equal(item["stage_labels"].numpy(), episode.stage_labels()[5:9])
    with pytest.raises(IndexError, match="slice 291 out of range: 291 slices"):
        slices[291]


def test_same_index_same_item(toy_file):
    first, second = load(toy_file).torch_dataset(3), load(toy_file).torch_dataset(3)
    for index in (0, 150, 290):
        a, b, again = first[index], second[index], first[index]
        for key in a:
            assert torch.equal(a[key], b[key]) and torch.equal(a[key], again[key])


def test_keys_and_channels_first(toy_file):
    slices = load(toy_file).torch_dataset(2, keys=["rgb_top"], channels_first=True)
    item = slices[0]
    assert set(item) == {"rgb_top", "actions", "rewards", "stage_labels", "episodes", "starts"}
    assert item["rgb_top"].shape == (3, 3, 64, 64)
    with pytest.raises(KeyError, match="no observation key"):
        load(toy_file).torch_dataset(2, keys=["rgb_front"])


def test_compact_file_needs_keys_empty(toy_compact):
    ds = load(toy_compact, render=False)
    with pytest.raises(DemoFormatError, match="compact file stores no observations"):
        ds.torch_dataset(3)
    item = ds.torch_dataset(3, keys=[])[0]
    assert set(item) == {"actions", "rewards", "stage_labels", "episodes", "starts"}


def test_dataloader_batches_have_the_layout_of_sample(toy_file):
    ds = load(toy_file)
    torch.manual_seed(0)
    loader = DataLoader(ds.torch_dataset(3), batch_size=8, shuffle=True, num_workers=0)
    batch = next(iter(loader))
    sampled = ds.sample(8, 3, as_torch=True)
    assert set(batch) == set(sampled)
    for key in batch:
        assert batch[key].shape == sampled[key].shape and batch[key].dtype == sampled[key].dtype
    assert sum(len(b["actions"]) for b in loader) == 3 * 98  # one epoch: every slice once


def test_dataloader_workers_open_the_file_themselves(toy_file):
    ds = load(toy_file)
    ds[0]  # the parent has the file open (and read from it) before the workers fork
    parent_items = _WhoRead(ds, 3)
    loader = DataLoader(parent_items, batch_size=16, shuffle=False, num_workers=2)
    seen, pids = 0, set()
    for batch in loader:
        assert torch.equal(batch["pid"], batch["file_pid"])  # each worker's own handle
        pids.update(batch["pid"].tolist())
        for row in (0, len(batch["starts"]) - 1):
            index = seen + row
            expected = parent_items[index]
            for key in ("rgb_top", "proprio", "actions", "rewards"):
                assert torch.equal(batch[key][row], expected[key]), (index, key)
        seen += len(batch["starts"])
    assert seen == len(parent_items) and os.getpid() not in pids and len(pids) == 2


def test_import_stagegym_demos_does_not_import_torch():
    code = "import sys, stagegym.demos; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
