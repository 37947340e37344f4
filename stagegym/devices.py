"""Torch device choice and its description, shared by the learned reward, the baselines and
the DEMO3 agent.

Example:
    >>> describe_device(resolve_device("cpu")).split()[0]
    'cpu'
"""

from __future__ import annotations

from stagegym.extras import missing_extra

try:
    import torch
except ImportError as exc:  # not in the core install
    raise missing_extra("torch", "reward", __name__, exc) from exc

__all__ = ["describe_device", "resolve_device"]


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
