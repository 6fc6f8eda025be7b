"""Meters that show whether a CLAW checkpoint predicts, is controllable, leaks, or has collapsed.

Shared by `ClawPolicy.forward` (logged during training) and `claw-diagnose` (any checkpoint +
dataset). All images here are clips `(B, c+1, 3, H, W)` in [-1, 1] at the model resolution; PSNR
uses data range 2, which equals PSNR of the same images in [0, 1] with range 1.

Sampling meters (each one c-step prediction from o_i with the probability-flow ODE; every
prediction of a clip starts from the *same* initial noise, so differences come from the inputs):
- `psnr_rollout`: world model with o_i and the latents the LAM infers from the true clip.
- `psnr_random`: same, with random unit latents; `delta_psnr` = psnr_rollout - psnr_random is the
  controllability metric (ΔPSNR, paper Table 7): high means the latents steer the prediction.
- `psnr_zonly`: the z-only pass (no o_i) with the inferred latents; `psnr_zonly_shuffled`: the same
  with latents rolled by one across the batch (another clip's latents: a no-information baseline
  of equal statistics). `leakage_psnr` = psnr_zonly - psnr_zonly_shuffled: near 0 means z says
  nothing about *this* clip's frames beyond the motion; large means z encodes the future frames.
- `psnr_copy_first`: PSNR of repeating o_i for every target, the do-nothing baseline that
  `psnr_rollout` has to beat.
Baselines (`--policy.objective`, docs/reference/model.md "Baselines: LAPO and AdaWorld"): the random latents of `psnr_random`
come from each LAM's own space (unit directions for CLAW, uniformly drawn codes for LAPO's VQ, the
N(0, I) prior for AdaWorld's β-VAE). A deterministic FDM (LAPO, AdaWorld stage 1) makes one
deterministic prediction per clip (the shared noise is ignored) and has no z-only pass, so
`psnr_zonly`, `psnr_zonly_shuffled` and `leakage_psnr` are NaN for it.
Latent meters (cheap): `latent_effective_rank` (1 = collapsed onto one direction, up to
latent_dim), `latent_mean_cosine` (1 = every latent identical), `latent_norm` (1 by construction).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F  # noqa: N812
from torch import Tensor

from lerobot_claw import CLAW, effective_rank, mean_pairwise_cosine, psnr

SAMPLING_METERS = (
    "psnr_rollout",
    "psnr_random",
    "delta_psnr",
    "psnr_zonly",
    "psnr_zonly_shuffled",
    "leakage_psnr",
    "psnr_copy_first",
)
LATENT_METERS = ("latent_effective_rank", "latent_mean_cosine", "latent_norm")


def latent_spread(z: Tensor) -> dict[str, float]:
    """Collapse meters of latents `(..., latent_dim)`, flattened over all leading dims."""
    flat = z.detach().float().reshape(-1, z.shape[-1])
    return {
        "latent_effective_rank": float(effective_rank(flat)),
        "latent_mean_cosine": float(mean_pairwise_cosine(flat)),
        "latent_norm": float(flat.norm(dim=-1).mean()),
    }


def random_unit_latents(shape: tuple[int, ...], generator: torch.Generator) -> Tensor:
    """Uniform directions on the unit sphere (normalised Gaussians), drawn on the generator's device."""
    return F.normalize(torch.randn(shape, generator=generator, device=generator.device), dim=-1)


def random_latents(model: CLAW, shape: tuple[int, ...], generator: torch.Generator) -> Tensor:
    """The ΔPSNR baseline's latents, from the LAM's own latent space: uniform unit directions (CLAW),
    uniformly drawn codes (LAPO's VQ), draws from the N(0, I) prior (AdaWorld's β-VAE). A model
    without a LAM of its own kind (any object with CLAW's encode/rollout interface) gets unit directions."""
    own = getattr(getattr(model, "lam", None), "random_latents", None)
    return own(shape, generator) if own is not None else random_unit_latents(shape, generator)


@torch.no_grad()
def per_sample_psnrs(model: CLAW, clip: Tensor, num_steps: int, seed: int = 0) -> dict[str, Tensor]:
    """Per-sample PSNRs `(B,)` of the five predictions and the copy baseline for a clip batch.

    Returns the latents under `"latents"` `(B, c, latent_dim)` as well.
    """
    first, target = clip[:, 0], clip[:, 1:]  # (B, 3, H, W), (B, c, 3, H, W)
    b = clip.shape[0]
    gen = torch.Generator(device="cpu").manual_seed(seed)
    noise = torch.randn(target.shape, generator=gen).to(device=clip.device, dtype=clip.dtype)
    z = model.encode(clip)  # (B, c, latent_dim)
    z_random = random_latents(model, tuple(z.shape), gen).to(device=z.device, dtype=z.dtype)
    # Another clip's latents; with one sample there is no other clip, so fall back to random ones.
    z_other = z.roll(1, dims=0) if b > 1 else z_random

    def predict(latents: Tensor, with_cond: bool) -> Tensor:
        return model.predict(first, latents, num_steps=num_steps, with_cond=with_cond, noise=noise)

    if getattr(model, "deterministic", False):
        # A deterministic FDM has no z-only pass (no loss trains it): the leakage meters are NaN.
        nan = torch.full((b,), float("nan"), device=clip.device)
        zonly, zonly_shuffled = nan, nan
    else:
        zonly, zonly_shuffled = psnr(predict(z, False), target), psnr(predict(z_other, False), target)
    return {
        "psnr_rollout": psnr(predict(z, True), target),
        "psnr_random": psnr(predict(z_random, True), target),
        "psnr_zonly": zonly,
        "psnr_zonly_shuffled": zonly_shuffled,
        "psnr_copy_first": psnr(first[:, None].expand_as(target), target),
        "latents": z,
    }


def meter_summary(psnrs: dict[str, Tensor]) -> dict[str, float]:
    """Means of per-sample PSNRs and the derived differences and latent spread: every meter key."""
    out = {k: float(v.float().mean()) for k, v in psnrs.items() if k != "latents"}
    out["delta_psnr"] = out["psnr_rollout"] - out["psnr_random"]
    out["leakage_psnr"] = out["psnr_zonly"] - out["psnr_zonly_shuffled"]
    out.update(latent_spread(psnrs["latents"]))
    return {k: out[k] for k in (*SAMPLING_METERS, *LATENT_METERS)}


def compute_meters(model: CLAW, clip: Tensor, num_steps: int, seed: int = 0) -> dict[str, float]:
    """Every meter on one clip batch `(B, c+1, 3, H, W)` in [-1, 1] (eval mode while measuring)."""
    was_training = model.training
    model.eval()
    try:
        return meter_summary(per_sample_psnrs(model, clip, num_steps, seed))
    finally:
        model.train(was_training)
