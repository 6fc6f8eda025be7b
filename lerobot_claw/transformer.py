"""Transformer pieces shared by the LAM (ViT) and the world model (U-ViT).

Pre-norm blocks with a fused QKV projection and torch's scaled_dot_product_attention, so the same
code picks the fused CPU/GPU attention kernels and runs unchanged under bf16 autocast.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import partial

import torch
import torch.nn.functional as F
from torch import Tensor, nn

AttendFn = Callable[[Tensor, Tensor, Tensor], Tensor]

_KERNELS = ("auto", "sdpa", "matmul")
_attention_kernel = "auto"


def set_attention_kernel(kernel: str) -> None:
    """Picks how `attention` runs: "sdpa" (torch's fused kernels), "matmul" (bmm + softmax) or "auto".

    "auto" uses "matmul" on CPU when a backward pass will follow and "sdpa" otherwise: on CPU the
    fused bf16 SDPA forward is faster than bmm + softmax, but its backward is slower, and a whole
    paper-size training step is faster with "matmul" (docs/log/2026-12-12-model-speed.md). The matmul
    path stores the attention probabilities, so it costs memory (B·heads·L·keys per block).
    """
    global _attention_kernel
    if kernel not in _KERNELS:
        raise ValueError(f"attention kernel must be one of {_KERNELS}, got {kernel!r}")
    _attention_kernel = kernel


def resolve_kernel(q: Tensor, k: Tensor, v: Tensor) -> str:
    """The kernel `attention` will use for these tensors ("sdpa" or "matmul")."""
    kernel = _attention_kernel
    if kernel == "auto":
        training = torch.is_grad_enabled() and (q.requires_grad or k.requires_grad or v.requires_grad)
        kernel = "matmul" if q.device.type == "cpu" and training else "sdpa"
    return kernel


class _InPlaceSoftmax(torch.autograd.Function):
    """softmax over the last dim, computed in the score buffer itself, after `fill(scores)` has
    set the masked entries to -inf in place.

    The scores are the attention bmm's fresh output (its backward needs q and k, not this), so
    nothing else reads the buffer. Working in place saves an allocation and a write of the largest
    tensors of a training step, and the backward needs no mask: masked probabilities are exactly 0,
    so the plain softmax backward already gives them zero gradient (autograd's own handling of an
    in-place masked fill would pass over the whole gradient once more). Together with the in-place
    backward this is a measurable share of the attention's time (docs/log/2026-12-12-model-speed.md).
    """

    @staticmethod
    def forward(ctx, scores: Tensor, fill: Callable[[Tensor], None] | None) -> Tensor:
        if fill is not None:
            fill(scores)
        torch._softmax(scores, -1, False, out=scores)
        ctx.mark_dirty(scores)
        ctx.save_for_backward(scores)
        return scores

    @staticmethod
    def backward(ctx, grad: Tensor) -> tuple[Tensor, None]:
        (probs,) = ctx.saved_tensors
        # The incoming gradient is the bmm backward's fresh buffer; reuse it when it is a plain one.
        if grad.is_contiguous() and grad.dtype == probs.dtype:
            return torch._softmax_backward_data(grad, probs, -1, probs.dtype, grad_input=grad), None
        return torch._softmax_backward_data(grad, probs, -1, probs.dtype), None


def masked_softmax_(scores: Tensor, fill: Callable[[Tensor], None] | None = None) -> Tensor:
    """Softmax of a fresh score tensor, in place (see `_InPlaceSoftmax`); `fill` masks it first."""
    if scores.requires_grad:
        return _InPlaceSoftmax.apply(scores, fill)
    if fill is not None:
        fill(scores)
    return torch._softmax(scores, -1, False, out=scores)


def attention(q: Tensor, k: Tensor, v: Tensor, mask: Tensor | None = None) -> Tensor:
    """softmax(q kᵀ / sqrt(d) masked) v with a boolean mask (True = may attend), broadcast like SDPA's."""
    kernel = resolve_kernel(q, k, v)
    if kernel == "sdpa":
        return F.scaled_dot_product_attention(q, k, v, attn_mask=mask)
    scores = (q * q.shape[-1] ** -0.5) @ k.transpose(-1, -2)
    # Masked scores become -inf, so their softmax weight is exactly 0: the mask stays exact.
    fill = None if mask is None else (lambda x: x.masked_fill_(~mask, float("-inf")))
    return masked_softmax_(scores, fill) @ v


class Attention(nn.Module):
    """Multi-head self-attention; `mask` is a boolean (L, L) or (B, 1, L, L), True = may attend."""

    def __init__(self, dim: int, heads: int, qkv_bias: bool = True):
        super().__init__()
        if dim % heads != 0:
            raise ValueError(f"embedding dim {dim} must be divisible by the number of heads {heads}")
        self.heads = heads
        self.qkv = nn.Linear(dim, 3 * dim, bias=qkv_bias)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: Tensor, mask: Tensor | None = None, attend: AttendFn | None = None) -> Tensor:
        """`attend(q, k, v)` replaces masked dense attention (the U-ViT's block-sparse path)."""
        b, n, d = x.shape
        qkv = self.qkv(x).view(b, n, 3, self.heads, d // self.heads).permute(2, 0, 3, 1, 4)
        q, k, v = qkv.unbind(0)  # each (B, heads, L, head_dim)
        if attend is not None:
            y = attend(q, k, v)
        else:
            y = attention(q, k, v, mask)
        return self.proj(y.transpose(1, 2).reshape(b, n, d))


class Mlp(nn.Module):
    def __init__(self, dim: int, hidden: int):
        super().__init__()
        self.fc1 = nn.Linear(dim, hidden)
        self.fc2 = nn.Linear(hidden, dim)

    def forward(self, x: Tensor) -> Tensor:
        # Exact (erf) GELU, as U-ViT/ViT: on CPU its bf16 kernel is also faster than the tanh form.
        return self.fc2(F.gelu(self.fc1(x)))


class Block(nn.Module):
    """Pre-norm transformer block; with `skip=True` it first fuses a U-ViT long skip (concat + linear)."""

    def __init__(self, dim: int, heads: int, mlp_ratio: float = 4.0, skip: bool = False, qkv_bias: bool = True):
        super().__init__()
        self.skip_linear = nn.Linear(2 * dim, dim) if skip else None
        self.norm1 = nn.LayerNorm(dim)
        self.attn = Attention(dim, heads, qkv_bias)
        self.norm2 = nn.LayerNorm(dim)
        self.mlp = Mlp(dim, int(dim * mlp_ratio))

    def forward(
        self,
        x: Tensor,
        mask: Tensor | None = None,
        skip: Tensor | None = None,
        attend: AttendFn | None = None,
        mod: tuple[Tensor, ...] | None = None,
    ) -> Tensor:
        """`mod`: optional per-token adaLN modulation (shift1, scale1, gate1, shift2, scale2, gate2),
        each broadcastable to x; all zeros is the unmodulated block (gates act as 1 + gate)."""
        if self.skip_linear is not None:
            if skip is None:
                raise ValueError("this block was built with a long skip; pass the matching in-block output")
            x = self.skip_linear(torch.cat([x, skip], dim=-1))
        if mod is None:
            x = x + self.attn(self.norm1(x), mask, attend)
            return x + self.mlp(self.norm2(x))
        shift1, scale1, gate1, shift2, scale2, gate2 = mod
        x = x + (1 + gate1) * self.attn(self.norm1(x) * (1 + scale1) + shift1, mask, attend)
        return x + (1 + gate2) * self.mlp(self.norm2(x) * (1 + scale2) + shift2)


def patchify(images: Tensor, patch_size: int) -> Tensor:
    """(..., C, H, W) -> (..., H/p * W/p, p*p*C), row-major over patches."""
    *lead, c, h, w = images.shape
    p = patch_size
    x = images.reshape(*lead, c, h // p, p, w // p, p)
    x = x.movedim(-5, -1)  # (..., H/p, p, W/p, p, C)
    x = x.transpose(-4, -3)  # (..., H/p, W/p, p, p, C)
    return x.reshape(*lead, (h // p) * (w // p), p * p * c)


def unpatchify(tokens: Tensor, patch_size: int, channels: int, height: int, width: int) -> Tensor:
    """Inverse of `patchify`: (..., N, p*p*C) -> (..., C, H, W)."""
    *lead, _, _ = tokens.shape
    p = patch_size
    x = tokens.reshape(*lead, height // p, width // p, p, p, channels)
    x = x.transpose(-4, -3)  # (..., H/p, p, W/p, p, C)
    x = x.movedim(-1, -5)  # (..., C, H/p, p, W/p, p)
    return x.reshape(*lead, channels, height, width)


def timestep_embedding(t: Tensor, dim: int, max_period: float = 10000.0) -> Tensor:
    """Sinusoidal embedding of continuous diffusion times t in [0, 1] (scaled by 1000, as for DDPM steps)."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, device=t.device, dtype=torch.float32) / half)
    args = 1000.0 * t.float()[:, None] * freqs[None]
    emb = torch.cat([torch.cos(args), torch.sin(args)], dim=-1)
    if dim % 2:
        emb = F.pad(emb, (0, 1))
    return emb


INIT_SCHEMES = ("mimetic", "vit")


def init_weights(module: nn.Module, linear_init: Callable[[Tensor], object] | None = None) -> None:
    """Linears by `linear_init` (default ViT-style truncated-normal 0.02), zero biases, unit
    LayerNorms; for `Module.apply`, e.g. `partial(init_weights, linear_init=nn.init.xavier_uniform_)`."""
    if isinstance(module, nn.Linear):
        if linear_init is None:
            nn.init.trunc_normal_(module.weight, std=0.02)
        else:
            linear_init(module.weight)
        if module.bias is not None:
            nn.init.zeros_(module.bias)
    elif isinstance(module, nn.LayerNorm):
        nn.init.ones_(module.weight)
        nn.init.zeros_(module.bias)


@torch.no_grad()
def mimetic_attention_init(attn: Attention) -> None:
    """Mimetic initialisation of self-attention (Trockman & Kolter, ICML 2023), noise-free form:
    W_q = W_k (so q·k starts as a similarity of the normalised tokens and tokens with the same
    positional code attend to each other) and W_o W_v = -I (so a token that attends to its twin,
    e.g. the same place in the other frame, starts out carrying the difference of the two).
    Each head gets its own slice of one orthonormal basis. Why: with the ViT 0.02 init a small LAM
    could not learn even a supervised action readout in 1,200 steps and the world model took ~3x
    longer to learn to copy o_i (docs/log/2026-12-12-model-learning.md, "Learning at CPU scale")."""
    d = attn.proj.in_features
    qk = torch.linalg.qr(torch.randn(d, d))[0].T  # (D, D) orthonormal rows, split over the heads
    vo = torch.linalg.qr(torch.randn(d, d))[0].T
    attn.qkv.weight[:d] = qk
    attn.qkv.weight[d : 2 * d] = qk
    attn.qkv.weight[2 * d :] = vo
    attn.proj.weight.copy_(-vo.T)


def init_transformer(
    module: nn.Module, blocks: list[nn.Module], tables: list[nn.Parameter], spatial: nn.Parameter, scheme: str
) -> None:
    """Applies an init scheme to a whole network: "mimetic" (default: xavier linears, mimetic
    attention in every block, the spatial positional table `spatial` at std 1) or "vit"
    (truncated-normal 0.02, timm/U-ViT). `tables` are all learned embeddings, `spatial` among them."""
    if scheme not in INIT_SCHEMES:
        raise ValueError(f"init scheme must be one of {INIT_SCHEMES}, got {scheme!r}")
    mimetic = scheme == "mimetic"
    module.apply(partial(init_weights, linear_init=nn.init.xavier_uniform_) if mimetic else init_weights)
    if mimetic:
        for block in blocks:
            mimetic_attention_init(block.attn)
    for table in tables:
        nn.init.trunc_normal_(table, std=0.02)
    if mimetic:
        # A unit-scale spatial code, as large as the normalised content, so that the same place in
        # another frame (or in o_i) is recognisable to the q = k attention from the first step.
        nn.init.normal_(spatial, std=1.0)


def check_image_geometry(image_size: int, patch_size: int) -> None:
    if image_size % patch_size != 0:
        raise ValueError(
            f"image_size={image_size} is not divisible by patch_size={patch_size}; "
            "pick a patch size that divides the image size (the paper uses 64 and 4)"
        )

