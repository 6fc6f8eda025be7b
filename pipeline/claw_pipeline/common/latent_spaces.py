"""The latent space `claw-plan`'s CEM searches, per objective (docs/reference/claw-paper-eval.md, "How CEM samples per objective").

Each model is planned in the space its world model was trained on:

- `claw`: unit-norm 32-d latents. Samples from N(mean, std²) (first N(0, I)) are ℓ2-normalised
  (`mpc_cem(project_to_sphere=True)`, the behaviour claw-plan always had).
- `adaworld` (β-VAE LAM): the prior N(0, I). Samples are Gaussian and used as they are: no projection
  (the world model reads posterior means, which the KL term pulls towards the prior).
- `lapo` (VQ LAM): the codebook. Samples are Gaussian, then the quantiser's rule maps each group's
  sub-vector to its nearest *used* codebook entry (one the EMA ever assigned in training; entries
  never assigned keep their random initial value and the FDM never saw them), so every candidate
  the world model sees is a code pair it was trained on. The first distribution is the spread of
  the used entries (per dim, their mean and std; all entries when fewer than 2 were used), so it
  follows the codebook's scale, which is the encoder's, not unit scale.

The latent → action lookup follows the same geometry: cosine nearest neighbour on the sphere (CLAW,
unchanged), Euclidean for the baselines (magnitude is part of a Gaussian or a code latent).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import Tensor

SPACES = {"claw": "unit_sphere", "adaworld": "gaussian_prior", "lapo": "vq_codebook"}


@dataclass
class LatentSpace:
    name: str  # unit_sphere | gaussian_prior | vq_codebook
    metric: str  # the lookup's nearest neighbour: cosine | euclidean
    init_mean: Tensor  # (d,)
    init_std: Tensor  # (d,)
    project: Callable[[Tensor], Tensor] | None  # (..., d) -> (..., d) in the space; None: identity

    def cem_kwargs(self, horizon: int) -> dict:
        """mpc_cem keyword arguments that sample in this space."""
        d = len(self.init_mean)
        if self.name == "unit_sphere":  # exactly what claw-plan did before the baselines
            return {"project_to_sphere": True}
        return {"project_to_sphere": False, "project": self.project,
                "init_mean": self.init_mean.expand(horizon, d).clone(), "init_std": self.init_std}

    def contains(self, z: Tensor, atol: float = 1e-5) -> bool:
        """Whether every latent of z (..., d) lies in the space."""
        z = z.float().reshape(-1, z.shape[-1])
        if self.name == "unit_sphere":
            return bool(torch.allclose(z.norm(dim=-1), torch.ones(len(z)), atol=atol))
        if self.name == "vq_codebook":
            return bool(torch.allclose(self.project(z), z, atol=atol, rtol=0))
        return bool(torch.isfinite(z).all())


def used_entries(quantizer) -> Tensor:
    """(G, K) True where training ever assigned the entry (its EMA count is > 0); a group with none
    used counts all of its entries."""
    used = quantizer.ema_count > 0
    return torch.where(used.any(-1, keepdim=True), used, torch.ones_like(used))


def quantise_fn(quantizer) -> Callable[[Tensor], Tensor]:
    """The VQ quantiser's nearest-entry rule (Euclidean, per group) applied to (..., d) samples,
    restricted to the used entries: the codes the FDM was trained on."""
    used = used_entries(quantizer)

    def project(z: Tensor) -> Tensor:
        flat = z.reshape(-1, z.shape[-1]).to(quantizer.codebook.device).float()
        with torch.no_grad():
            x = flat.view(len(flat), quantizer.groups, quantizer.code_dim).transpose(0, 1)  # (G, N, d)
            dist = torch.cdist(x, quantizer.codebook.float()).masked_fill(~used[:, None, :], float("inf"))
            q = quantizer.lookup(dist.argmin(dim=-1).transpose(0, 1))  # (N, G) -> (N, latent_dim)
        return q.to(z.device, z.dtype).reshape(z.shape)
    return project


def codebook_spread(quantizer) -> tuple[Tensor, Tensor]:
    """Per latent dim, the mean and std over each group's used codebook entries (all if none used)."""
    means, stds, used = [], [], used_entries(quantizer)
    for g in range(quantizer.groups):
        entries = quantizer.codebook[g].float()  # (K, code_dim)
        if int(used[g].sum()) >= 2:
            entries = entries[used[g]]
        means.append(entries.mean(0))
        stds.append(entries.std(0, unbiased=False))
    return torch.cat(means).cpu(), torch.cat(stds).cpu()


def latent_space(policy) -> LatentSpace:
    """The space of a `claw`-type checkpoint (any objective)."""
    objective = policy.config.objective
    d = int(policy.config.latent_dim)
    zeros, ones = torch.zeros(d), torch.ones(d)
    if objective == "claw":
        return LatentSpace("unit_sphere", "cosine", zeros, ones, None)
    if objective == "adaworld":
        return LatentSpace("gaussian_prior", "euclidean", zeros, ones, None)
    if objective == "lapo":
        quantizer = policy.model.lam.quantizer
        mean, std = codebook_spread(quantizer)
        return LatentSpace("vq_codebook", "euclidean", mean, std, quantise_fn(quantizer))
    raise ValueError(f"claw-plan has no latent space for objective {objective!r}; known: {sorted(SPACES)}")
