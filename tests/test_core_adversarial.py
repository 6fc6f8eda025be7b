"""Gradient reversal and the δ schedule of paper §3.2."""

from __future__ import annotations

import math

import pytest
import torch

from lerobot_claw import adversarial_weight, grad_reverse


def test_grl_forward_identity_backward_minus_delta():
    x = torch.randn(4, 7, requires_grad=True)
    upstream = torch.randn(4, 7)
    y = grad_reverse(x, 0.3)
    assert torch.equal(y, x)
    y.backward(upstream)
    assert torch.equal(x.grad, upstream * -0.3)


def test_delta_schedule():
    assert adversarial_weight(0, 100) == 0.0
    assert adversarial_weight(50, 100) == pytest.approx(2 / (1 + math.exp(-5)) - 1, abs=1e-12)
    unclipped = 2 / (1 + math.exp(-10)) - 1
    assert unclipped > 0.999
    assert adversarial_weight(100, 100) == 0.999
    assert adversarial_weight(10_000, 100) == 0.999  # p is clipped at 1
    assert adversarial_weight(100, 100, cap=1.0) == pytest.approx(unclipped)
    values = [adversarial_weight(s, 100) for s in range(0, 101, 10)]
    assert values == sorted(values)
