"""Image and latent-space meters: PSNR, effective rank and mean pairwise cosine (collapse)."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor


def psnr(pred: Tensor, target: Tensor, data_range: float = 2.0) -> Tensor:
    """Per-sample PSNR in dB over all but the first dim; data_range=2 for images in [-1, 1]."""
    if pred.shape != target.shape:
        raise ValueError(f"psnr needs equal shapes, got {tuple(pred.shape)} and {tuple(target.shape)}")
    mse = (pred.float() - target.float()).pow(2).flatten(1).mean(dim=1)
    return 10.0 * torch.log10(data_range**2 / mse.clamp_min(1e-12))


def effective_rank(z: Tensor) -> Tensor:
    """exp(entropy) of the normalised singular values of z (N, d) (Roy & Vetterli 2007).

    Not mean-centred: all latents pointing the same way (collapse) gives 1, spread over d
    orthogonal directions gives d.
    """
    z = z.float().reshape(-1, z.shape[-1])
    s = torch.linalg.svdvals(z)
    p = s / s.sum().clamp_min(1e-12)
    entropy = -(p * torch.log(p.clamp_min(1e-30))).sum()
    return torch.exp(entropy)


def mean_pairwise_cosine(z: Tensor) -> Tensor:
    """Mean cosine similarity over distinct pairs of rows of z (N, d); 1 means every latent is the same."""
    z = F.normalize(z.float().reshape(-1, z.shape[-1]), dim=-1)
    n = z.shape[0]
    if n < 2:
        return torch.ones((), device=z.device)
    total = z.sum(dim=0).pow(2).sum()  # sum over all ordered pairs incl. i == j
    return (total - n) / (n * (n - 1))
