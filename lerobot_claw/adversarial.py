"""Adversarial latent regularisation (paper §3.2): gradient reversal and its δ schedule."""

from __future__ import annotations

import math

import torch
from torch import Tensor


class _GradReverse(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x: Tensor, delta: float) -> Tensor:
        ctx.delta = float(delta)
        return x.view_as(x)

    @staticmethod
    def backward(ctx, grad: Tensor) -> tuple[Tensor, None]:
        return grad * (-ctx.delta), None


def grad_reverse(x: Tensor, delta: float) -> Tensor:
    """Identity in the forward pass; multiplies the incoming gradient by -delta in the backward pass."""
    return _GradReverse.apply(x, delta)


def adversarial_weight(step: int, n_steps: int, gamma: float = 10.0, cap: float = 0.999) -> float:
    """δ = min(2 / (1 + exp(-γ p)) - 1, cap) with p = min(1, step / n_steps); n_steps <= 0 means p = 1."""
    p = 1.0 if n_steps <= 0 else min(1.0, max(0.0, step / n_steps))
    return min(2.0 / (1.0 + math.exp(-gamma * p)) - 1.0, cap)
