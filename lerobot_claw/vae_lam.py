"""A β-VAE latent action model: AdaWorld's LAM (Gao et al. 2025) on the project's ViT encoder.

The ViT LAM's head (`LatentActionModel` built with 2·latent_dim outputs, read before any
normalisation by `embed`) gives the posterior mean μ and log-variance log σ² of a diagonal Gaussian
q(z | o_i, o_{i+1}). In training mode `forward` returns the reparameterised sample z = μ + σ·ε and
keeps the KL term to the N(0, I) prior in `last_aux`; in eval mode it returns μ (the latent every
caller sees at inference: relabelling, diagnosis, and always, in any mode, once `frozen` is set, as
for the frozen LAM of AdaWorld's stage 2). The latents
are not unit-normalised: their scale is the β-VAE's.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from .lam import LatentActionModel


class VariationalLAM(nn.Module):
    unit_norm = False

    def __init__(self, encoder: LatentActionModel, beta: float = 2e-4, logvar_clamp: float = 10.0):
        """`encoder` must have latent_dim = 2 x the latent's dim (mean and log-variance)."""
        super().__init__()
        if encoder.latent_dim % 2:
            raise ValueError(f"the encoder's latent_dim {encoder.latent_dim} must be 2 x the latent dim")
        if beta < 0:
            raise ValueError(f"beta={beta} must be >= 0")
        self.encoder, self.beta, self.logvar_clamp = encoder, float(beta), float(logvar_clamp)
        self.latent_dim = encoder.latent_dim // 2
        self.image_size, self.in_channels = encoder.image_size, encoder.in_channels
        self.last_aux: dict[str, Tensor] = {}
        # Set by AdaWorld's stage 2: the frozen LAM gives its posterior mean even in training mode.
        self.frozen = False

    def posterior(self, o_prev: Tensor, o_next: Tensor) -> tuple[Tensor, Tensor]:
        """(mean, log-variance), each (B, latent_dim), in fp32."""
        h = self.encoder.embed(o_prev, o_next).float()
        mean, logvar = h.chunk(2, dim=-1)
        return mean, logvar.clamp(-self.logvar_clamp, self.logvar_clamp)

    def forward(self, o_prev: Tensor, o_next: Tensor) -> Tensor:
        mean, logvar = self.posterior(o_prev, o_next)
        if not self.training or self.frozen:
            self.last_aux = {}
            return mean
        z = mean + torch.exp(0.5 * logvar) * torch.randn_like(mean)
        # KL(N(μ, σ²) || N(0, I)), summed over the latent dims, averaged over the batch.
        kl = 0.5 * (mean.pow(2) + logvar.exp() - 1.0 - logvar).sum(-1).mean()
        self.last_aux = {"loss": self.beta * kl, "kl": kl.detach()}
        return z

    def random_latents(self, shape: tuple[int, ...], generator: torch.Generator) -> Tensor:
        """Draws from the N(0, I) prior (the ΔPSNR baseline of a β-VAE LAM)."""
        return torch.randn(shape, generator=generator, device=generator.device)
