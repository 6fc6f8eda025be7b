"""Vector quantisation of the latent action: LAPO's bottleneck (Schmidt & Jiang, ICLR 2024).

`VectorQuantizer` cuts a `(B, latent_dim)` vector into `groups` sub-vectors of `latent_dim // groups`
dims and replaces each by its nearest entry (Euclidean) of that group's codebook of `codebook_size`
entries. As in LAPO's `VQEmbeddingEMA` (VQ-VAE with EMA codebook updates, van den Oord et al. 2017):
- the codebooks are buffers, moved by exponential moving averages of the encoder outputs assigned to
  each entry (decay 0.999, Laplace-smoothed counts), in training mode only, never by the optimiser;
  unlike LAPO's code the averages are zero-debiased (as Sonnet's VQ-EMA): LAPO's start inflates the
  used entries by ~init/(1 - decay) for the first thousand steps and blows unused ones up, which a
  CPU run of a few thousand steps would not outgrow;
- the encoder is pulled towards its code by the commitment loss `commitment · ‖h - sg(q)‖²` (0.05);
- the straight-through estimator `q + (h - sg(h))`: the value is exactly the code `q`, the gradient
  of the world model's loss w.r.t. the latent goes to `h` unchanged.
LAPO's own sizes: codes of 16 dims, 64 entries per codebook, commitment 0.05, decay 0.999, entries
initialised uniform in ±5/K. Here the latent keeps the project's 32 dims, as 2 groups of 16
(docs/reference/model.md, "Baselines: LAPO and AdaWorld").

`QuantizedLAM` is the LAPO inverse-dynamics model: the project's ViT LAM (its head output before
any normalisation, `LatentActionModel.embed`) followed by the quantiser. Its latents are the
quantised vectors themselves, not unit-normalised.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F  # noqa: N812
from torch import Tensor, nn

from .lam import LatentActionModel


class VectorQuantizer(nn.Module):
    def __init__(
        self,
        latent_dim: int = 32,
        groups: int = 2,
        codebook_size: int = 64,
        commitment: float = 0.05,
        decay: float = 0.999,
        eps: float = 1e-5,
    ):
        super().__init__()
        if groups < 1 or latent_dim % groups:
            raise ValueError(f"latent_dim={latent_dim} must split into groups={groups} equal parts")
        if codebook_size < 2:
            raise ValueError(f"codebook_size={codebook_size} must be >= 2")
        if not 0.0 <= decay < 1.0:
            raise ValueError(f"decay={decay} must be in [0, 1)")
        self.latent_dim, self.groups, self.codebook_size = latent_dim, groups, codebook_size
        self.code_dim = latent_dim // groups
        self.commitment, self.decay, self.eps = float(commitment), float(decay), float(eps)
        bound = 5.0 / codebook_size
        codebook = torch.empty(groups, codebook_size, self.code_dim).uniform_(-bound, bound)
        self.register_buffer("codebook", codebook)  # (G, K, d)
        self.register_buffer("ema_count", torch.zeros(groups, codebook_size))
        self.register_buffer("ema_weight", torch.zeros_like(codebook))
        self.register_buffer("ema_steps", torch.zeros((), dtype=torch.long))

    def indices(self, h: Tensor) -> Tensor:
        """(B, latent_dim) -> (B, G) index of the nearest entry of each group's codebook."""
        x = h.detach().float().view(h.shape[0], self.groups, self.code_dim).transpose(0, 1)  # (G, B, d)
        dist = torch.cdist(x, self.codebook.float())  # (G, B, K)
        return dist.argmin(dim=-1).transpose(0, 1)  # (B, G)

    def lookup(self, indices: Tensor) -> Tensor:
        """(B, G) indices -> (B, latent_dim) the concatenated codebook entries."""
        groups = torch.arange(self.groups, device=indices.device)
        return self.codebook[groups[None, :], indices].flatten(1)

    def forward(self, h: Tensor) -> tuple[Tensor, dict[str, Tensor]]:
        """h (B, latent_dim) -> (z, aux): z has the value of the codes and h's gradient; aux holds
        `loss` (the commitment term), `perplexity` (mean over groups of exp(entropy of code use)),
        `indices` (B, G)."""
        h = h.float()
        idx = self.indices(h)
        q = self.lookup(idx)  # codes before this step's EMA update, as in LAPO
        if self.training:
            self._ema_update(h.detach(), idx)
        commit = self.commitment * F.mse_loss(h, q.detach())
        z = q.detach() + (h - h.detach())
        with torch.no_grad():
            use = F.one_hot(idx, self.codebook_size).float().mean(0)  # (G, K)
            perplexity = torch.exp(-(use * torch.log(use + 1e-10)).sum(-1)).mean()
        return z, {"loss": commit, "perplexity": perplexity, "indices": idx}

    @torch.no_grad()
    def _ema_update(self, h: Tensor, idx: Tensor) -> None:
        """EMA of each entry's assignment count and input sum, zero-debiased (Sonnet's VQ-EMA): the
        averages start at 0 and are divided by 1 - decay^steps, so a code is the mean of its recent
        inputs from the first step on. Entries never assigned keep their initial value."""
        x = h.view(h.shape[0], self.groups, self.code_dim).transpose(0, 1)  # (G, B, d)
        onehot = F.one_hot(idx.transpose(0, 1), self.codebook_size).float()  # (G, B, K)
        self.ema_count.mul_(self.decay).add_(onehot.sum(1), alpha=1 - self.decay)
        self.ema_weight.mul_(self.decay).add_(torch.bmm(onehot.transpose(1, 2), x), alpha=1 - self.decay)
        self.ema_steps += 1
        debias = 1.0 - self.decay ** float(self.ema_steps)
        count, weight = self.ema_count / debias, self.ema_weight / debias
        n = count.sum(-1, keepdim=True)
        count = (count + self.eps) / (n + self.codebook_size * self.eps) * n  # Laplace smoothing
        used = (self.ema_count > 0).unsqueeze(-1)
        self.codebook.copy_(torch.where(used, weight / count.unsqueeze(-1), self.codebook))

    def random_codes(self, shape: tuple[int, ...], generator: torch.Generator) -> Tensor:
        """Latents `(*shape[:-1], latent_dim)` of uniformly drawn codes (the ΔPSNR baseline of a VQ LAM)."""
        n = int(torch.tensor(shape[:-1]).prod()) if len(shape) > 1 else 1
        idx = torch.randint(self.codebook_size, (n, self.groups), generator=generator, device=generator.device)
        return self.lookup(idx.to(self.codebook.device)).view(*shape[:-1], self.latent_dim)


class QuantizedLAM(nn.Module):
    """LAPO's latent inverse-dynamics model: ViT LAM head output -> vector quantiser.

    `forward` returns the quantised latent (straight-through in training) and keeps the bottleneck's
    terms of that call in `last_aux` (commitment loss, perplexity, indices) for the training loss.
    """

    unit_norm = False

    def __init__(self, encoder: LatentActionModel, quantizer: VectorQuantizer):
        super().__init__()
        if encoder.latent_dim != quantizer.latent_dim:
            raise ValueError(f"encoder latent_dim {encoder.latent_dim} != quantizer latent_dim {quantizer.latent_dim}")
        self.encoder, self.quantizer = encoder, quantizer
        self.latent_dim, self.image_size = encoder.latent_dim, encoder.image_size
        self.in_channels = encoder.in_channels
        self.last_aux: dict[str, Tensor] = {}

    def forward(self, o_prev: Tensor, o_next: Tensor) -> Tensor:
        z, self.last_aux = self.quantizer(self.encoder.embed(o_prev, o_next))
        return z

    def random_latents(self, shape: tuple[int, ...], generator: torch.Generator) -> Tensor:
        return self.quantizer.random_codes(shape, generator)
