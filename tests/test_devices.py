"""Device choice and the CPU allocator setting the trainers apply."""

from __future__ import annotations

import platform
import subprocess
import sys

import pytest
import torch

from stagegym import devices
from stagegym.devices import describe_device, keep_freed_memory, resolve_device

_SAME_RESULT = """
import torch
from stagegym.devices import keep_freed_memory
def product():
    torch.manual_seed(0)
    x = torch.randn(3000, 3000)  # 36 MB: above glibc's largest mmap threshold
    return (x @ x).sum()
before = product()
kept = keep_freed_memory()
print(kept, bool(product() == before), bool(product() == before))
"""


def test_resolve_and_describe_the_cpu() -> None:
    assert resolve_device("cpu") == torch.device("cpu")
    assert resolve_device("auto").type in ("cpu", "cuda")
    assert describe_device(torch.device("cpu")).startswith("cpu (")


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="needs glibc's mallopt")
def test_keeping_freed_memory_applies_on_glibc_and_changes_no_result() -> None:
    out = subprocess.run(
        [sys.executable, "-c", _SAME_RESULT], capture_output=True, text=True, check=True
    ).stdout
    assert out.split() == ["True", "True", "True"]


def test_keeping_freed_memory_is_a_no_op_off_linux(monkeypatch) -> None:
    monkeypatch.setattr(sys, "platform", "darwin")
    assert keep_freed_memory() is False


def test_configure_process_sets_threads_and_keeps_memory_on_cpu_only(monkeypatch) -> None:
    calls = []
    monkeypatch.setattr(devices, "keep_freed_memory", lambda: calls.append(1) or True)
    before = torch.get_num_threads()
    try:
        devices.configure_process("cpu", threads=1)
        assert torch.get_num_threads() == 1 and calls == [1]
        devices.configure_process("cpu", keep_memory=False)
        devices.configure_process("meta")
        assert calls == [1] and torch.get_num_threads() == 1  # threads=0: left as they are
    finally:
        torch.set_num_threads(before)
