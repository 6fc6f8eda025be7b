"""A fresh z-only decoder: how much of the next frame a set of latents lets a *new* world model read.

The adversarial z-only pass (`adversarial.py`, paper §3) trains the world model's z-only pass as the
LAM's opponent. So the checkpoint's own z-only figure (claw-diagnose's `leakage_psnr`) says how well
z hides the future frame from that one opponent, not how much of it z holds; and without the
adversary that pass is never trained, so the figure cannot compare Adv with No-Adv. This meter asks
an opponent that took no part in training: a new world model (the caller builds it with the
checkpoint's architecture) is trained on the z-only task alone: predict x_{i+s} from z, no o_i,
with the model's own time distribution, loss weighting and output parameterisation. It is scored
on held-out pairs with their true latents against the same latents shuffled across pairs:

- `leak_psnr`: PF-ODE sample PSNR with the true z minus with the shuffled z, from the same noise;
- `loss_gain`: 1 - (z-only loss with the true z) / (with the shuffled z), same t and noise: the
  share of the decoder's error that z removes. A latent that is exactly the action gains ≈ 0 (the
  action alone does not say where things are); a latent that is the next frame gains most.

Pure torch: latents `(N, latent_dim)` and frames `(N, C, H, W)` in [-1, 1], any source.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

from .claw import CLAW
from .metrics import psnr

WARMUP_STEPS = 50  # linear learning-rate warm-up of the decoder
CHUNK = 256  # pairs per world-model call when scoring


def _check(z: Tensor, frames: Tensor, name: str) -> None:
    if z.dim() != 2 or frames.dim() != 4 or len(z) != len(frames):
        raise ValueError(
            f"{name}: latents must be (N, latent_dim) and frames (N, C, H, W) with the same N, "
            f"got {tuple(z.shape)} and {tuple(frames.shape)}"
        )


def train_zonly_decoder(
    model: CLAW,
    z: Tensor,
    frames: Tensor,
    steps: int,
    batch_size: int,
    lr: float,
    seed: int = 0,
    betas: tuple[float, float] = (0.9, 0.99),
    progress: Callable[[int], None] | None = None,
) -> CLAW:
    """Trains `model.world_model` in place on the z-only task (x = `frames[i]` from `z[i]`) and returns `model` in eval mode.

    Only the world model's parameters move (AdamW, no weight decay, `WARMUP_STEPS` of linear
    warm-up); `model.lam` is not used. Batches are drawn with replacement from a generator seeded by
    `seed`, so a run is reproducible. `progress(step)` is called after every step.
    """
    _check(z, frames, "train_zonly_decoder")
    if steps < 1 or batch_size < 1:
        raise ValueError(f"train_zonly_decoder needs steps >= 1 and batch_size >= 1, got {steps} and {batch_size}")
    with torch.enable_grad():  # callers may hold no_grad (claw-diagnose does)
        device = next(model.world_model.parameters()).device
        wm = model.world_model.train()
        opt = torch.optim.AdamW(wm.parameters(), lr=lr, betas=tuple(betas), weight_decay=0.0)
        gen = torch.Generator().manual_seed(seed)
        for step in range(steps):
            for group in opt.param_groups:
                group["lr"] = lr * min(1.0, (step + 1) / WARMUP_STEPS)
            idx = torch.randint(len(z), (batch_size,), generator=gen)
            x0, zb = frames[idx][:, None], z[idx][:, None]
            t = model.sde.sample_time(batch_size, generator=gen)
            noise = torch.randn(x0.shape, generator=gen)
            x0, zb, t, noise = x0.to(device), zb.to(device), t.to(device), noise.to(device)
            x_t = model.sde.add_noise(x0, t, noise)
            loss = model._eps_loss(wm(x_t, t, zb, None), model.output_target(x0, noise, t), model.time_weight(t))
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            if progress is not None:
                progress(step + 1)
    return model.eval()


def other_pair_index(n: int, generator: torch.Generator) -> Tensor:
    """For each of n >= 2 pairs, the index of another pair whose latent it gets (a random permutation
    whose fixed points take their predecessor's draw, which is never their own index)."""
    if n < 2:
        raise ValueError(f"shuffling latents across pairs needs at least 2 pairs, got {n}")
    perm = torch.randperm(n, generator=generator)
    return torch.where(perm == torch.arange(n), perm.roll(1), perm)


@torch.no_grad()
def score_zonly_decoder(model: CLAW, z: Tensor, frames: Tensor, num_steps: int, seed: int = 0) -> dict[str, float]:
    """Held-out z-only loss and PF-ODE PSNR of `model`, true z against z shuffled across pairs.

    Both arms share the diffusion times, the training noise and the sampler's start noise, so the
    difference is z's alone. Returns `leak_psnr`, `psnr_true`, `psnr_shuffled`, `loss_true`,
    `loss_shuffled` and `loss_gain`.
    """
    _check(z, frames, "score_zonly_decoder")
    model = model.eval()
    device = next(model.world_model.parameters()).device
    gen = torch.Generator().manual_seed(seed)
    n = len(z)
    perm = other_pair_index(n, gen)
    x0 = frames[:, None]
    t = model.sde.sample_time(n, generator=gen)
    noise = torch.randn(x0.shape, generator=gen)
    x_t = model.sde.add_noise(x0, t, noise)
    target = model.output_target(x0, noise, t)
    first = torch.zeros_like(frames)  # not read by a z-only prediction
    start = torch.randn(x0.shape, generator=torch.Generator().manual_seed(seed + 1))
    losses, psnrs = {}, {}
    for arm, latents in (("true", z), ("shuffled", z[perm])):
        out, pred = [], []
        for i in range(0, n, CHUNK):
            part = slice(i, i + CHUNK)
            zc = latents[part, None].to(device)
            out.append(model.world_model(x_t[part].to(device), t[part].to(device), zc, None).cpu())
            pred.append(model.predict(first[part].to(device), zc, num_steps=num_steps, with_cond=False,
                                      noise=start[part].to(device)).cpu())  # fmt: skip
        losses[arm] = float(model._eps_loss(torch.cat(out), target, model.time_weight(t)))
        psnrs[arm] = float(psnr(torch.cat(pred), x0).mean())
    return {
        "leak_psnr": psnrs["true"] - psnrs["shuffled"],
        "psnr_true": psnrs["true"],
        "psnr_shuffled": psnrs["shuffled"],
        "loss_true": losses["true"],
        "loss_shuffled": losses["shuffled"],
        "loss_gain": 1.0 - losses["true"] / losses["shuffled"],
    }
