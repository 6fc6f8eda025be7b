"""Variance-preserving SDE (Song et al. 2021) with the paper's linear β schedule (β0=0.1, β1=20).

Notation: `alpha(t)` is the signal variance ᾱ(t) = exp(2·log_mean_coeff(t)), so
x_t = sqrt(ᾱ) x_0 + sqrt(1 - ᾱ) ε, matching eq. (1) of the paper where α(t) multiplies under a sqrt.
"""

from __future__ import annotations

import torch
from torch import Tensor


class VPSDE:
    def __init__(self, beta_0: float = 0.1, beta_1: float = 20.0, t_eps: float = 1e-3):
        # t_eps keeps training times away from t=0, where σ(t) -> 0 and ε is unidentifiable.
        self.beta_0, self.beta_1, self.t_eps = float(beta_0), float(beta_1), float(t_eps)

    def beta(self, t: Tensor) -> Tensor:
        return self.beta_0 + t * (self.beta_1 - self.beta_0)

    def log_mean_coeff(self, t: Tensor) -> Tensor:
        return -0.25 * t**2 * (self.beta_1 - self.beta_0) - 0.5 * t * self.beta_0

    def alpha(self, t: Tensor) -> Tensor:
        """Signal variance ᾱ(t)."""
        return torch.exp(2.0 * self.log_mean_coeff(t))

    def sigma(self, t: Tensor) -> Tensor:
        """Noise standard deviation sqrt(1 - ᾱ(t)); expm1 keeps it accurate near t=0."""
        return torch.sqrt(-torch.expm1(2.0 * self.log_mean_coeff(t)))

    @staticmethod
    def _expand(v: Tensor, like: Tensor) -> Tensor:
        return v.reshape(v.shape + (1,) * (like.dim() - v.dim())).to(like.dtype)

    def add_noise(self, x0: Tensor, t: Tensor, noise: Tensor) -> Tensor:
        """x_t = sqrt(ᾱ(t)) x0 + σ(t) noise; t has shape (B,) and broadcasts over the rest of x0."""
        mean = self._expand(torch.exp(self.log_mean_coeff(t)), x0)
        std = self._expand(self.sigma(t), x0)
        return mean * x0 + std * noise

    def sample_time(
        self, n: int, generator: torch.Generator | None = None, device: torch.device | str | None = None
    ) -> Tensor:
        """t ~ U(t_eps, 1), shape (n,), float32."""
        u = torch.rand(n, generator=generator, device=device if generator is None else generator.device)
        return (self.t_eps + (1.0 - self.t_eps) * u).to(device)
