"""Torch device choice and its description, shared by the learned reward, the baselines and
the DEMO3 agent.

Example:
    >>> describe_device(resolve_device("cpu")).split()[0]
    'cpu'
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

from stagegym.extras import missing_extra

try:
    import torch
except ImportError as exc:  # not in the core install
    raise missing_extra("torch", "reward", __name__, exc) from exc

__all__ = ["configure_process", "describe_device", "keep_freed_memory", "resolve_device"]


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
    threads = torch.get_num_threads()
    return f"cpu ({threads} thread{'' if threads == 1 else 's'})"


#: glibc's ``mallopt`` parameters (``malloc.h``)
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3


def keep_freed_memory(limit: int = 1 << 30) -> bool:
    """Let this process's C heap keep freed blocks of up to ``limit`` bytes for reuse.

    glibc serves every allocation above its mmap threshold (at most 32 MiB) with a fresh
    ``mmap`` and unmaps it when freed, so a CPU update whose image batches and conv
    activations are that large page-faults (and zeroes) all of that memory again on every
    step: on the pixel-5M benchmark the world model's encoder takes about twice as long as it
    does on reused memory. This raises the mmap and trim thresholds to ``limit`` (the process
    then holds on to up to that much freed memory). It changes no result, only where memory
    comes from; it applies to the whole process and is a no-op (returning ``False``) where
    the C library is not glibc.

    Example:
        >>> keep_freed_memory() in (True, False)
        True
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
    except OSError:
        return False
    # musl and others may export a mallopt that ignores these parameters: glibc only
    if not (hasattr(libc, "gnu_get_libc_version") and hasattr(libc, "mallopt")):
        return False
    mallopt = libc.mallopt
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    value = min(int(limit), 2**31 - 1)
    return bool(mallopt(_M_MMAP_THRESHOLD, value)) and bool(mallopt(_M_TRIM_THRESHOLD, value))


def configure_process(
    device: str | torch.device, *, threads: int = 0, keep_memory: bool = True
) -> None:
    """The process-wide settings a trainer's config asks for: torch's CPU thread count
    (``threads``; 0 leaves torch's default) and, on a CPU device with ``keep_memory``,
    :func:`keep_freed_memory`.

    Example:
        >>> configure_process("cpu", threads=torch.get_num_threads())
    """
    if threads:
        torch.set_num_threads(threads)
    if keep_memory and resolve_device(device).type == "cpu":
        keep_freed_memory()
