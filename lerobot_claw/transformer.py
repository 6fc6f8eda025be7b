"""Transformer pieces shared by the LAM (ViT) and the world model (U-ViT).

Pre-norm blocks with a fused QKV projection and torch's scaled_dot_product_attention, so the same
code picks the fused CPU/GPU attention kernels and runs unchanged under bf16 autocast.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
import torch.nn.functional as F
from torch import Tensor, nn

AttendFn = Callable[[Tensor, Tensor, Tensor], Tensor]

_KERNELS = ("auto", "sdpa", "matmul")
_attention_kernel = "auto"


def set_attention_kernel(kernel: str) -> None:
    """Picks how `attention` runs: "sdpa" (torch's fused kernels), "matmul" (bmm + softmax) or "auto".

    "auto" uses "matmul" on CPU when a backward pass will follow and "sdpa" otherwise: on CPU the
    fused bf16 SDPA forward is ~2x faster than bmm + softmax, but its backward is ~2x slower, and a
    whole paper-size training step measured ~20 % faster with "matmul" (docs/model.md). The matmul
    path stores the attention probabilities, so it costs memory (B·heads·L·keys per block).
    """
    global _attention_kernel
    if kernel not in _KERNELS:
        raise ValueError(f"attention kernel must be one of {_KERNELS}, got {kernel!r}")
    _attention_kernel = kernel


def attention(q: Tensor, k: Tensor, v: Tensor, mask: Tensor | None = None) -> Tensor:
    """softmax(q kᵀ / sqrt(d) masked) v with a boolean mask (True = may attend), broadcast like SDPA's."""
    kernel = _attention_kernel
    if kernel == "auto":
        training = torch.is_grad_enabled() and (q.requires_grad or k.requires_grad or v.requires_grad)
        kernel = "matmul" if q.device.type == "cpu" and training else "sdpa"
    if kernel == "sdpa":
        return F.scaled_dot_product_attention(q, k, v, attn_mask=mask)
    scores = (q * q.shape[-1] ** -0.5) @ k.transpose(-1, -2)
    if mask is not None:
        # Masked scores become -inf, so their softmax weight is exactly 0: the mask stays exact.
        scores = scores.masked_fill(~mask, float("-inf"))
    return torch.softmax(scores, dim=-1) @ v


class Attention(nn.Module):
    """Multi-head self-attention; `mask` is a boolean (L, L) or (B, 1, L, L), True = may attend."""

    def __init__(self, dim: int, heads: int):
        super().__init__()
        if dim % heads != 0:
            raise ValueError(f"embedding dim {dim} must be divisible by the number of heads {heads}")
        self.heads = heads
        self.qkv = nn.Linear(dim, 3 * dim)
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
        return self.fc2(F.gelu(self.fc1(x), approximate="tanh"))


class Block(nn.Module):
    """Pre-norm transformer block; with `skip=True` it first fuses a U-ViT long skip (concat + linear)."""

    def __init__(self, dim: int, heads: int, mlp_ratio: float = 4.0, skip: bool = False):
        super().__init__()
        self.skip_linear = nn.Linear(2 * dim, dim) if skip else None
        self.norm1 = nn.LayerNorm(dim)
        self.attn = Attention(dim, heads)
        self.norm2 = nn.LayerNorm(dim)
        self.mlp = Mlp(dim, int(dim * mlp_ratio))

    def forward(
        self,
        x: Tensor,
        mask: Tensor | None = None,
        skip: Tensor | None = None,
        attend: AttendFn | None = None,
    ) -> Tensor:
        if self.skip_linear is not None:
            if skip is None:
                raise ValueError("this block was built with a long skip; pass the matching in-block output")
            x = self.skip_linear(torch.cat([x, skip], dim=-1))
        x = x + self.attn(self.norm1(x), mask, attend)
        return x + self.mlp(self.norm2(x))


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


def init_weights(module: nn.Module) -> None:
    """ViT-style init: truncated-normal(0.02) linears, zero biases, unit LayerNorms."""
    if isinstance(module, nn.Linear):
        nn.init.trunc_normal_(module.weight, std=0.02)
        if module.bias is not None:
            nn.init.zeros_(module.bias)
    elif isinstance(module, nn.LayerNorm):
        nn.init.ones_(module.weight)
        nn.init.zeros_(module.bias)


def check_image_geometry(image_size: int, patch_size: int) -> None:
    if image_size % patch_size != 0:
        raise ValueError(
            f"image_size={image_size} is not divisible by patch_size={patch_size}; "
            "pick a patch size that divides the image size (the paper uses 64 and 4)"
        )
