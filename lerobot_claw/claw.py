"""CLAW: the LAM and the U-ViT world model trained jointly with adversarial latent regularisation.

Loss (paper eq. 1 and §3.2), for a clip o_i..o_{i+c}:
  z_k      = LAM(o_{i+k-1}, o_{i+k})                       k = 1..c, one batched LAM call
  loss_cond  = ‖ε - UViT(x_t, t, z, o_i)‖²                  (mean over pixels and batch)
  loss_zonly = ‖ε - UViT(x_t, t, GRL_δ(z), None)‖²          same t and ε as the conditioned pass
  loss       = loss_cond + loss_zonly
The world model descends on both terms (it learns to predict from z alone, the "adversary"); the
gradient reversal on z makes the LAM ascend on the z-only term with weight δ, so z is pushed to carry
no more about o_{i+1} than what o_i cannot explain. Sharing t and ε between the passes makes the
difference loss_zonly - loss_cond a paired, low-variance leakage signal.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .adversarial import grad_reverse
from .lam import LatentActionModel
from .metrics import mean_pairwise_cosine
from .sampler import probability_flow_sample
from .uvit import UViT
from .vpsde import VPSDE


class CLAW(nn.Module):
    def __init__(self, lam: LatentActionModel, world_model: UViT, sde: VPSDE | None = None):
        super().__init__()
        if lam.latent_dim != world_model.latent_dim:
            raise ValueError(
                f"LAM latent_dim {lam.latent_dim} != world model latent_dim {world_model.latent_dim}"
            )
        if lam.image_size != world_model.image_size or lam.in_channels != world_model.in_channels:
            raise ValueError("LAM and world model must use the same image_size and in_channels")
        self.lam, self.world_model = lam, world_model
        self.sde = sde if sde is not None else VPSDE()

    @property
    def max_actions(self) -> int:
        return self.world_model.max_actions

    def _check_clip(self, frames: Tensor, name: str = "frames") -> None:
        frame = (self.lam.in_channels, self.lam.image_size, self.lam.image_size)
        if frames.dim() != 5 or tuple(frames.shape[2:]) != frame or frames.shape[1] < 2:
            raise ValueError(f"{name} must be (B, T>=2, {frame}) in [-1, 1], got {tuple(frames.shape)}")

    def encode(self, frames: Tensor) -> Tensor:
        """(B, T, C, H, W) -> (B, T-1, latent_dim): one LAM call over all B·(T-1) consecutive pairs."""
        self._check_clip(frames)
        b, t = frames.shape[:2]
        z = self.lam(frames[:, :-1].flatten(0, 1), frames[:, 1:].flatten(0, 1))
        return z.view(b, t - 1, -1)

    def training_loss(
        self,
        frames: Tensor,
        delta: float,
        adversarial: bool = True,
        generator: torch.Generator | None = None,
        measure_zonly: bool = True,
    ) -> dict[str, Tensor]:
        """frames (B, c+1, C, H, W) in [-1, 1] -> dict of scalar tensors (loss has the graph).

        With `adversarial=False` (the paper's "No Adv." ablation) the z-only pass is still evaluated
        under no_grad when `measure_zonly` (a leakage meter), but it is not part of `loss`.
        """
        self._check_clip(frames)
        b, c = frames.shape[0], frames.shape[1] - 1
        if c > self.max_actions:
            raise ValueError(
                f"clip has {c} transitions but the world model takes at most max_actions={self.max_actions}"
            )
        z = self.encode(frames)  # (B, c, latent)
        cond, x0 = frames[:, 0], frames[:, 1:]
        gen_device = generator.device if generator is not None else frames.device
        t = self.sde.sample_time(b, generator=generator, device=gen_device).to(frames.device)
        noise = torch.randn(x0.shape, generator=generator, device=gen_device, dtype=x0.dtype).to(
            frames.device
        )
        x_t = self.sde.add_noise(x0, t, noise)
        loss_cond = F.mse_loss(self.world_model(x_t, t, z, cond).float(), noise.float())
        if adversarial:
            eps_z = self.world_model(x_t, t, grad_reverse(z, delta), None)
            loss_zonly = F.mse_loss(eps_z.float(), noise.float())
            loss = loss_cond + loss_zonly
        else:
            if measure_zonly:
                with torch.no_grad():
                    loss_zonly = F.mse_loss(self.world_model(x_t, t, z, None).float(), noise.float())
            else:
                loss_zonly = torch.full((), float("nan"), device=frames.device)
            loss = loss_cond
        with torch.no_grad():
            zf = z.detach().flatten(0, 1)
            extras = {
                "z_norm": zf.norm(dim=-1).mean(),
                "z_pairwise_cos": mean_pairwise_cosine(zf),
                "delta": torch.tensor(float(delta) if adversarial else 0.0, device=frames.device),
            }
        return {"loss": loss, "loss_cond": loss_cond, "loss_zonly": loss_zonly, **extras}

    @torch.no_grad()
    def predict(
        self,
        first: Tensor,
        z: Tensor,
        num_steps: int = 50,
        generator: torch.Generator | None = None,
        with_cond: bool = True,
        noise: Tensor | None = None,
    ) -> Tensor:
        """One chunk: first (B, C, H, W), z (B, c, latent) with c <= max_actions -> frames (B, c, C, H, W) in [-1, 1].

        `with_cond=False` is the z-only prediction (the leakage meter). Noise is drawn from
        `generator` unless given, so the result is deterministic for a seeded generator.
        """
        b, c = z.shape[:2]
        if c > self.max_actions:
            raise ValueError(
                f"predict takes at most max_actions={self.max_actions} latents; use rollout for {c}"
            )
        shape = (b, c, self.world_model.in_channels, self.world_model.image_size, self.world_model.image_size)
        if noise is None:
            gen_device = generator.device if generator is not None else first.device
            noise = torch.randn(shape, generator=generator, device=gen_device, dtype=first.dtype).to(
                first.device
            )
        cond = first if with_cond else None

        def eps_fn(x: Tensor, t: Tensor) -> Tensor:
            return self.world_model(x, t, z, cond)

        return probability_flow_sample(eps_fn, self.sde, noise, num_steps=num_steps).clamp(-1.0, 1.0)

    @torch.no_grad()
    def rollout(
        self, first: Tensor, z: Tensor, num_steps: int = 50, generator: torch.Generator | None = None
    ) -> Tensor:
        """Any length L: chunks of max_actions latents, each conditioned on the last generated frame.

        first (B, C, H, W), z (B, L, latent) -> (B, L, C, H, W).
        """
        if z.dim() != 3 or z.shape[1] < 1:
            raise ValueError(f"rollout needs latents of shape (B, L>=1, latent_dim), got {tuple(z.shape)}")
        chunks, current = [], first
        for start in range(0, z.shape[1], self.max_actions):
            chunk = self.predict(current, z[:, start : start + self.max_actions], num_steps, generator)
            chunks.append(chunk)
            current = chunk[:, -1]
        return torch.cat(chunks, dim=1)
