"""Building blocks of the world model: SimNorm, normed MLPs, a vectorised Q ensemble and the
pixel encoder.

Example:
    >>> import torch
    >>> z = SimNorm(8)(torch.randn(2, 16))
    >>> torch.allclose(z.view(2, 2, 8).sum(-1), torch.ones(2, 2))
    True
    >>> enc = conv_encoder(image_size=64, latent_dim=32, simnorm_dim=8)
    >>> enc(torch.zeros(1, 3, 64, 64, dtype=torch.uint8)).shape
    torch.Size([1, 32])
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Sequence

import torch
from torch import nn
from torch.nn import functional as F

from stagegym.errors import RunWarning

__all__ = [
    "Ensemble",
    "Mish",
    "NormedLinear",
    "PixelPreprocess",
    "ShiftAug",
    "SimNorm",
    "SparseDropout",
    "conv_encoder",
    "fuse_activations",
    "fused_compile_seconds",
    "mish",
    "mlp",
]


#: beyond this, tanh(softplus(x)) is 1 in every float format (and exp would overflow fp16)
_MISH_SATURATION = 20.0


class _MishFunction(torch.autograd.Function):
    """Mish with its derivative written out: one ``exp`` forward, a few products backward."""

    @staticmethod
    def forward(ctx: torch.autograd.function.FunctionCtx, x: torch.Tensor) -> torch.Tensor:
        exp = x.clamp(max=_MISH_SATURATION).exp_()
        n = (exp + 2).mul_(exp)
        # tanh(log(1 + e^x)) = ((1+e^x)^2 - 1) / ((1+e^x)^2 + 1) = n / (n + 2)
        tanh_softplus = n.div_(n + 2)
        ctx.save_for_backward(x, exp, tanh_softplus)
        return x * tanh_softplus

    @staticmethod
    def backward(ctx: torch.autograd.function.FunctionCtx, grad: torch.Tensor) -> torch.Tensor:
        x, exp, tanh_softplus = ctx.saved_tensors  # type: ignore[attr-defined]
        sigmoid = exp / (exp + 1)
        return grad * (tanh_softplus + x * (1 - tanh_softplus * tanh_softplus) * sigmoid)


def mish(x: torch.Tensor) -> torch.Tensor:
    """``x * tanh(softplus(x))``, the same function as ``F.mish`` (to float rounding).

    Why not ``F.mish``: on x86 CPUs PyTorch's Mish kernel is ~10x slower than SiLU's and was
    over half of a planning step (1M model); this form is 2.4x faster forward and 1.4x faster
    forward + backward there.

    Example:
        >>> x = torch.linspace(-30, 30, 1001, dtype=torch.float64)
        >>> bool(torch.allclose(mish(x), F.mish(x), atol=1e-12))
        True
    """
    if torch.is_grad_enabled() and x.requires_grad:
        return _MishFunction.apply(x)
    # in place where nothing else holds the tensor: 30 % faster than fresh tensors per op
    exp = x.clamp(max=_MISH_SATURATION).exp_()
    n = (exp + 2).mul_(exp)
    return n.div_(n + 2).mul_(x)


def _mish_and_factor(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    exp = x.clamp(max=_MISH_SATURATION).exp()
    n = (exp + 2) * exp
    tanh_softplus = n / (n + 2)
    return x * tanh_softplus, tanh_softplus


def _mish_grad(grad: torch.Tensor, x: torch.Tensor, tanh_softplus: torch.Tensor) -> torch.Tensor:
    return grad * (tanh_softplus + x * (1 - tanh_softplus * tanh_softplus) * torch.sigmoid(x))


class _FusedKernels:
    """:func:`mish`'s forward and backward through ``torch.compile``: one loop over the
    tensor each, where the eager form makes seven passes and eight. Compiled on first use
    (for each dtype; the tensors come flat, their length dynamic), the compilation timed into
    :attr:`compile_seconds`; where compiling fails, one :class:`RunWarning` and the eager
    form from then on."""

    def __init__(self) -> None:
        self.compile_seconds = 0.0
        self.failed: str | None = None
        self._seen: set[tuple[Callable[..., object], torch.dtype]] = set()
        self._compiled: dict[Callable[..., object], Callable[..., object]] = {}

    def call(self, fn: Callable[..., object], *args: torch.Tensor) -> object:
        if self.failed is not None:
            return fn(*args)
        compiled = self._compiled.get(fn)
        if compiled is None:
            compiled = self._compiled[fn] = torch.compile(fn, dynamic=True)
        key = (fn, args[0].dtype)
        if key in self._seen:
            return compiled(*args)
        start = time.perf_counter()
        try:
            out = compiled(*args)
        except (RuntimeError, OSError) as exc:  # no C++ compiler, a kernel it cannot build
            self.failed = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            warnings.warn(
                f"compile: torch.compile of the Mish activations failed ({self.failed}); "
                "running them eagerly (compile=false skips the attempt)",
                RunWarning,
                stacklevel=4,
            )
            return fn(*args)
        self.compile_seconds += time.perf_counter() - start
        self._seen.add(key)
        return out


_FUSED = _FusedKernels()


def fused_compile_seconds() -> float:
    """Seconds this process has spent compiling the fused Mish kernels (0 before any)."""
    return _FUSED.compile_seconds


class _FusedMishFunction(torch.autograd.Function):
    # the kernels see flat tensors: one compilation per dtype, whatever the rank
    @staticmethod
    def forward(ctx: torch.autograd.function.FunctionCtx, x: torch.Tensor) -> torch.Tensor:
        flat = x.reshape(-1)
        y, tanh_softplus = _FUSED.call(_mish_and_factor, flat)  # type: ignore[misc]
        ctx.save_for_backward(flat, tanh_softplus)
        return y.view(x.shape)

    @staticmethod
    def backward(ctx: torch.autograd.function.FunctionCtx, grad: torch.Tensor) -> torch.Tensor:
        flat, tanh_softplus = ctx.saved_tensors  # type: ignore[attr-defined]
        out = _FUSED.call(_mish_grad, grad.reshape(-1), flat, tanh_softplus)
        return out.view(grad.shape)  # type: ignore[attr-defined]


#: below this many elements a compiled kernel's call overhead outweighs the passes it saves
_FUSED_MIN_ELEMENTS = 1 << 15


def _fused_mish(x: torch.Tensor) -> torch.Tensor:
    # inside a compiled caller (the planner) the eager form is traced with it
    if torch.compiler.is_compiling() or x.numel() < _FUSED_MIN_ELEMENTS:
        return mish(x)
    if torch.is_grad_enabled() and x.requires_grad:
        return _FusedMishFunction.apply(x)
    return _FUSED.call(mish, x.reshape(-1)).view(x.shape)  # type: ignore[attr-defined]


class Mish(nn.Module):
    """:func:`mish` as a module; ``fused``: through compiled kernels
    (:func:`fuse_activations`), the same values to float rounding."""

    def __init__(self, fused: bool = False) -> None:
        super().__init__()
        self.fused = fused

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return _fused_mish(x) if self.fused else mish(x)

    def extra_repr(self) -> str:
        return "fused=True" if self.fused else ""


def fuse_activations(module: nn.Module, fused: bool = True) -> int:
    """Switch every :class:`Mish` in ``module`` to the compiled kernels (or back); returns
    how many it switched.

    Example:
        >>> net = mlp(4, [8, 8], 2)
        >>> fuse_activations(net), net[0].act
        (2, Mish(fused=True))
    """
    count = 0
    for child in module.modules():
        if isinstance(child, Mish):
            child.fused = fused
            count += 1
    return count


class SparseDropout(nn.Module):
    """Dropout for small ``p``, drawing random numbers only for the dropped elements.

    The same distribution as ``nn.Dropout(p)`` (each element zeroed independently with
    probability ``p``, the rest scaled by ``1 / (1 - p)``), drawn differently: the gaps
    between dropped elements of a Bernoulli(p) sequence are i.i.d. Geometric(p), so ~``n p``
    geometric draws place them all. ``nn.Dropout`` draws one number per element, which on a
    CPU cost more than the Q ensemble's matmuls (TD-MPC2's ``p = 0.01``: 100x fewer draws).

    Example:
        >>> _ = torch.manual_seed(0)
        >>> drop = SparseDropout(0.01)
        >>> y = drop(torch.ones(1000, 1000))
        >>> round(float((y == 0).float().mean()), 3), float(y.max())  # dropped share, scale
        (0.01, 1.0101009607315063)
        >>> bool((drop.eval()(torch.ones(3)) == 1).all())
        True
    """

    def __init__(self, p: float) -> None:
        super().__init__()
        if not 0.0 <= p < 1.0:
            raise ValueError(f"dropout probability must be in [0, 1), got {p}")
        self.p = p

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training or self.p == 0.0:
            return x
        return x * _dropout_scale(x.detach(), self.p).view_as(x)

    def extra_repr(self) -> str:
        return f"p={self.p}"


# an operator of its own, opaque to torch.compile: the dropped positions are data-dependent
# (a graph break otherwise), and as a seeded op it is drawn where eager draws it
@torch.library.custom_op(
    "demo3::sparse_dropout_scale", mutates_args=(), tags=(torch.Tag.nondeterministic_seeded,)
)
def _dropout_scale(like: torch.Tensor, p: float) -> torch.Tensor:
    """:class:`SparseDropout`'s factors for the ``like.numel()`` elements of ``like``, 0
    where dropped, else ``1 / (1 - p)``."""
    n, device, dtype = like.numel(), like.device, like.dtype
    mean = n * p
    draws = int(mean + 6 * math.sqrt(mean * (1 - p)) + 16)
    gaps = torch.empty(draws, device=device, dtype=torch.float64).geometric_(p)
    positions = gaps.cumsum(0).sub_(1)
    while positions[-1] < n - 1:  # not past the end yet (~1e-9 chance): draw more
        more = torch.empty(draws, device=device, dtype=torch.float64).geometric_(p)
        positions = torch.cat([positions, positions[-1] + more.cumsum(0)])
    positions = positions[positions < n].long()
    scale = torch.full((n,), 1.0 / (1.0 - p), device=device, dtype=dtype)
    scale[positions] = 0
    return scale


@_dropout_scale.register_fake
def _dropout_scale_shape(like: torch.Tensor, p: float) -> torch.Tensor:
    return like.new_empty(like.numel())


class SimNorm(nn.Module):
    """Simplicial normalisation: softmax over consecutive groups of ``dim`` features."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.dim = dim

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        shape = x.shape
        x = x.view(*shape[:-1], -1, self.dim)
        return F.softmax(x, dim=-1).view(shape)

    def extra_repr(self) -> str:
        return f"dim={self.dim}"


class NormedLinear(nn.Linear):
    """``Linear -> (Dropout) -> LayerNorm -> activation``."""

    def __init__(
        self,
        in_features: int,
        out_features: int,
        act: nn.Module | None = None,
        dropout: float = 0.0,
    ) -> None:
        super().__init__(in_features, out_features)
        self.ln = nn.LayerNorm(out_features)
        self.act = act if act is not None else Mish()
        self.dropout = SparseDropout(dropout) if dropout else None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = super().forward(x)
        if self.dropout is not None:
            x = self.dropout(x)
        return self.act(self.ln(x))


def mlp(
    in_dim: int,
    hidden: Sequence[int],
    out_dim: int,
    out_act: nn.Module | None = None,
    dropout: float = 0.0,
) -> nn.Sequential:
    """Normed hidden layers (Mish) then an output layer (plain Linear unless ``out_act``)."""
    dims = [in_dim, *hidden]
    layers: list[nn.Module] = [
        NormedLinear(dims[i], dims[i + 1], dropout=dropout * (i == 0)) for i in range(len(hidden))
    ]
    if out_act is None:
        layers.append(nn.Linear(dims[-1], out_dim))
    else:
        layers.append(NormedLinear(dims[-1], out_dim, act=out_act))
    return nn.Sequential(*layers)


class _EnsembleLinear(nn.Module):
    """``E`` independent linear layers applied in one batched matmul."""

    def __init__(self, members: int, in_features: int, out_features: int) -> None:
        super().__init__()
        bound = 1 / math.sqrt(in_features)
        self.weight = nn.Parameter(
            torch.empty(members, in_features, out_features).uniform_(-bound, bound)
        )
        self.bias = nn.Parameter(torch.empty(members, 1, out_features).uniform_(-bound, bound))

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # x: (E, B, in)
        return torch.baddbmm(self.bias, x, self.weight)


class Ensemble(nn.Module):
    """A vectorised ensemble of MLPs ``in -> hidden -> out`` (normed Mish hidden layers).

    ``forward(x, members=None)`` returns ``(E, ..., out)``; ``members`` (indices)
    evaluates only those members, which is what planning and the policy loss need.
    """

    def __init__(
        self, members: int, in_dim: int, hidden: Sequence[int], out_dim: int, dropout: float = 0.0
    ) -> None:
        super().__init__()
        dims = [in_dim, *hidden, out_dim]
        self.members = members
        self.linears = nn.ModuleList(
            _EnsembleLinear(members, dims[i], dims[i + 1]) for i in range(len(dims) - 1)
        )
        self.norms = nn.ModuleList(nn.LayerNorm(d) for d in hidden)
        self.act = Mish()
        self.dropout = SparseDropout(dropout) if dropout else None

    def forward(
        self, x: torch.Tensor, members: Sequence[int] | torch.Tensor | None = None
    ) -> torch.Tensor:
        lead = x.shape[:-1]
        h = x.reshape(1, -1, x.shape[-1])
        count = self.members if members is None else len(members)
        h = h.expand(count, -1, -1)
        idx = None if members is None else torch.as_tensor(members, device=x.device)
        for i, layer in enumerate(self.linears):
            weight = layer.weight if idx is None else layer.weight[idx]
            bias = layer.bias if idx is None else layer.bias[idx]
            h = torch.baddbmm(bias, h, weight)
            if i < len(self.norms):
                if i == 0 and self.dropout is not None:
                    h = self.dropout(h)
                h = self.act(self.norms[i](h))
        return h.reshape(count, *lead, -1)


class ShiftAug(nn.Module):
    """Random shifts of up to ``pad`` pixels (replicate padding), in training mode only."""

    def __init__(self, pad: int = 4) -> None:
        super().__init__()
        self.pad = pad

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training or self.pad == 0:
            return x
        n, _, h, _ = x.shape  # square images
        x = F.pad(x, (self.pad,) * 4, mode="replicate")
        eps = 1.0 / (h + 2 * self.pad)
        arange = torch.linspace(
            -1.0 + eps, 1.0 - eps, h + 2 * self.pad, device=x.device, dtype=x.dtype
        )[:h]
        arange = arange.unsqueeze(0).repeat(h, 1).unsqueeze(2)
        base_grid = (
            torch.cat([arange, arange.transpose(1, 0)], dim=2).unsqueeze(0).repeat(n, 1, 1, 1)
        )
        shift = torch.randint(0, 2 * self.pad + 1, (n, 1, 1, 2), device=x.device).to(x.dtype)
        grid = base_grid + shift * (2.0 / (h + 2 * self.pad))
        return F.grid_sample(x, grid, padding_mode="zeros", align_corners=False)


class PixelPreprocess(nn.Module):
    """uint8 ``[0, 255]`` -> float ``[-0.5, 0.5]``."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x.float().div(255.0).sub(0.5)


def _conv_out(size: int, kernel: int, stride: int) -> int:
    return (size - kernel) // stride + 1


def conv_encoder(
    image_size: int, latent_dim: int, simnorm_dim: int, channels: int = 32, shift: int = 4
) -> nn.Sequential:
    """The pixel encoder for ``(B, 3, S, S)`` uint8 images.

    Stride-2 convolutions (7x7, 5x5, then 3x3 while the map stays >= 4 px) and a final 3x3
    stride-1 layer, then a linear projection to the latent with SimNorm: 4 conv layers at
    64 px, 5 at 128 px (the paper's print-out), 6 at 224 px.
    """
    specs = [(7, 2), (5, 2)]
    size = _conv_out(_conv_out(image_size, 7, 2), 5, 2)
    while _conv_out(size, 3, 2) >= 4:
        specs.append((3, 2))
        size = _conv_out(size, 3, 2)
    specs.append((3, 1))
    size = _conv_out(size, 3, 1)
    if size < 1:
        raise ValueError(f"image_size {image_size} is too small for the pixel encoder")
    layers: list[nn.Module] = [PixelPreprocess(), ShiftAug(shift)]
    in_ch = 3
    for i, (kernel, stride) in enumerate(specs):
        layers.append(nn.Conv2d(in_ch, channels, kernel, stride))
        if i < len(specs) - 1:
            layers.append(nn.ReLU(inplace=True))
        in_ch = channels
    layers += [nn.Flatten(), nn.Linear(channels * size * size, latent_dim), SimNorm(simnorm_dim)]
    return nn.Sequential(*layers)
