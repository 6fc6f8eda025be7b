"""PSNR, effective rank and mean pairwise cosine on inputs with known answers."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from lerobot_claw import effective_rank, mean_pairwise_cosine, psnr


def test_psnr_per_sample():
    target = torch.zeros(2, 3, 4, 4)
    pred = target.clone()
    pred[0] += 0.1
    pred[1] += 0.2
    p = psnr(pred, target)  # data range 2 for [-1, 1]
    torch.testing.assert_close(p, torch.tensor([10 * math.log10(4 / 0.01), 10 * math.log10(4 / 0.04)]))


def test_effective_rank_extremes():
    same = F.normalize(torch.ones(50, 8), dim=-1)
    assert abs(float(effective_rank(same)) - 1.0) < 1e-3
    assert abs(float(effective_rank(torch.eye(8).repeat(4, 1))) - 8.0) < 1e-3
    spread = F.normalize(torch.randn(2000, 8, generator=torch.Generator().manual_seed(0)), dim=-1)
    assert 7.0 < float(effective_rank(spread)) <= 8.0


def test_mean_pairwise_cosine():
    z = torch.tensor([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]])
    # pairs: (1,2)=0, (1,3)=-1, (2,3)=0 -> mean -1/3
    torch.testing.assert_close(mean_pairwise_cosine(z), torch.tensor(-1 / 3))
    torch.testing.assert_close(mean_pairwise_cosine(torch.ones(5, 3)), torch.tensor(1.0))
