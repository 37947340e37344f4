"""The agent's faster Mish and dropout: the same function / distribution as PyTorch's."""

from __future__ import annotations

import pytest
import torch
from torch.nn import functional as F

from demo3_agent import layers
from demo3_agent.layers import Mish, SparseDropout, fuse_activations, mish, mlp


def test_mish_matches_pytorch_forward_and_backward() -> None:
    x = torch.linspace(-40, 40, 4001, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(mish, (x[::97].detach().requires_grad_(True),))
    mish(x).sum().backward()
    ours = x.grad.clone()
    x.grad = None
    F.mish(x).sum().backward()
    assert torch.allclose(ours, x.grad, atol=1e-10)
    for dtype in (torch.float32, torch.bfloat16):
        y = torch.randn(256, 64).to(dtype) * 5
        tol = 1e-5 if dtype == torch.float32 else 3e-2
        assert torch.allclose(mish(y).float(), F.mish(y.float()), atol=tol, rtol=tol)


def test_the_fused_mish_matches_the_eager_one_forward_and_backward(monkeypatch) -> None:
    """``compile``'s fused kernels: the same values and gradients to float rounding, for
    every rank and dtype the model feeds them, with and without autograd."""
    torch.manual_seed(0)
    monkeypatch.setattr(layers, "_FUSED_MIN_ELEMENTS", 0)  # else these would run eagerly
    net, fused = mlp(6, [32, 32], 3), mlp(6, [32, 32], 3)
    fused.load_state_dict(net.state_dict())
    assert fuse_activations(fused) == 2 and fuse_activations(net, fused=False) == 2
    for shape in [(5, 6), (17, 6), (3, 4, 6)]:
        x = torch.randn(*shape) * 3
        outs = [m(x).sum() for m in (net, fused)]
        torch.testing.assert_close(outs[1], outs[0])
        grads = [
            torch.autograd.grad(o, list(m.parameters()))
            for o, m in zip(outs, (net, fused), strict=True)
        ]
        for g_fused, g_eager in zip(grads[1], grads[0], strict=True):
            torch.testing.assert_close(g_fused, g_eager)
        with torch.no_grad():
            torch.testing.assert_close(fused(x), net(x))
    for dtype in (torch.float32, torch.bfloat16):
        y = torch.linspace(-40, 40, 801).to(dtype).requires_grad_(True)
        tol = 1e-5 if dtype == torch.float32 else 3e-2
        torch.testing.assert_close(Mish(fused=True)(y), mish(y), atol=tol, rtol=tol)
    assert layers.fused_compile_seconds() > 0


@pytest.mark.parametrize("p", [0.01, 0.2])
def test_sparse_dropout_drops_each_element_with_probability_p(p: float) -> None:
    torch.manual_seed(0)
    drop = SparseDropout(p)
    x = torch.ones(400, 500, requires_grad=True)
    y = drop(x)
    dropped = y == 0
    share = dropped.float().mean().item()
    sd = (p * (1 - p) / x.numel()) ** 0.5
    assert abs(share - p) < 5 * sd
    assert torch.allclose(y[~dropped], torch.tensor(1 / (1 - p)))
    # the drops are spread evenly over the tensor, not clustered at its start
    halves = dropped.view(2, -1).float().mean(1)
    assert (halves - p).abs().max() < 6 * sd * 2**0.5
    y.sum().backward()
    assert torch.equal(x.grad == 0, dropped)


def test_sparse_dropout_is_seeded_and_off_in_eval_mode() -> None:
    drop = SparseDropout(0.05)
    x = torch.randn(64, 64)
    torch.manual_seed(3)
    a = drop(x)
    torch.manual_seed(3)
    assert torch.equal(a, drop(x))
    assert torch.equal(drop.eval()(x), x)
    with pytest.raises(ValueError, match="probability"):
        SparseDropout(1.0)
