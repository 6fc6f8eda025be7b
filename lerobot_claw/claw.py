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

`target="residual"` (an option; the paper diffuses the frames themselves, the default "frame")
makes the conditioned pass diffuse the change x_{i+k} - o_i divided by `residual_scale` instead of
x_{i+k}: copying o_i is then free, and the loss is spent on what moved — the part z has to explain.
Predictions add o_i back (`predict`), so every caller still gets frames. The z-only pass has no o_i
to add a change to, so it still diffuses the frames: that keeps the adversary's question (what does z
alone say about x_{i+1}?), under which a z that encodes the next arm pose is penalised in full. (A
z-only pass on the change would only see half of such a leak: the new place, not the old one.)
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .adversarial import grad_reverse
from .lam import LatentActionModel
from .lam_view import shift_clips
from .metrics import mean_pairwise_cosine
from .sampler import check_sampler, sample
from .uvit import UViT
from .vpsde import VPSDE

TARGETS = ("frame", "residual")
LOSS_WEIGHTINGS = ("none", "min_snr")
PREDICTIONS = ("eps", "v")


class CLAW(nn.Module):
    def __init__(
        self,
        lam: LatentActionModel,
        world_model: UViT,
        sde: VPSDE | None = None,
        target: str = "frame",
        residual_scale: float = 0.1,
        loss_weighting: str = "none",
        min_snr_gamma: float = 5.0,
        prediction: str = "eps",
        sampler: str = "euler",
    ):
        """`loss_weighting="min_snr"` (an option; the paper's plain ε-MSE is "none") weights each
        sample's ε-MSE by min(SNR(t), γ) / SNR(t) (Min-SNR-γ, Hang et al. 2023), in both passes alike:
        the nearly clean times, where x_t gives the frame away and z cannot matter, stop dominating.

        `prediction="v"` (an option; the paper predicts ε, "eps") trains the world model to output
        v = sqrt(ᾱ) ε - σ x0 (Salimans & Ho 2022) and converts it to ε for the sampler. Its MSE is the
        x0 error times 1 + SNR: at high noise the world model is trained like a deterministic decoder
        of x0 from (o_i, z), where z's information matters most, instead of being weighted by SNR ≈ 0.

        `sampler` is the PF-ODE solver `predict` and `rollout` use unless told otherwise (`SAMPLERS` of
        sampler.py; the paper's Euler, "euler", by default)."""
        super().__init__()
        if prediction not in PREDICTIONS:
            raise ValueError(f"prediction must be one of {PREDICTIONS}, got {prediction!r}")
        self.prediction = prediction
        self.sampler = check_sampler(sampler)
        if loss_weighting not in LOSS_WEIGHTINGS:
            raise ValueError(f"loss_weighting must be one of {LOSS_WEIGHTINGS}, got {loss_weighting!r}")
        self.loss_weighting, self.min_snr_gamma = loss_weighting, float(min_snr_gamma)
        if target not in TARGETS:
            raise ValueError(f"CLAW target must be one of {TARGETS}, got {target!r}")
        if not residual_scale > 0:
            raise ValueError(f"residual_scale must be > 0, got {residual_scale}")
        self.target, self.residual_scale = target, float(residual_scale)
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
        lam_shift: int = 0,
    ) -> dict[str, Tensor]:
        """frames (B, c+1, C, H, W) in [-1, 1] -> dict of scalar tensors (loss has the graph).

        With `adversarial=False` (the paper's "No Adv." ablation) the z-only pass is still evaluated
        under no_grad when `measure_zonly` (a leakage meter), but it is not part of `loss`.
        `lam_shift > 0` (not in the paper) shows the LAM each clip translated by a random offset of
        up to that many pixels (`lam_view.shift_clips`); the world model keeps the frames as they are.
        """
        self._check_clip(frames)
        b, c = frames.shape[0], frames.shape[1] - 1
        if c > self.max_actions:
            raise ValueError(
                f"clip has {c} transitions but the world model takes at most max_actions={self.max_actions}"
            )
        z = self.encode(shift_clips(frames, lam_shift, generator))  # (B, c, latent)
        cond, future = frames[:, 0], frames[:, 1:]
        x0 = self.to_target(future, cond)
        gen_device = generator.device if generator is not None else frames.device
        t = self.sde.sample_time(b, generator=generator, device=gen_device).to(frames.device)
        noise = torch.randn(x0.shape, generator=generator, device=gen_device, dtype=x0.dtype).to(
            frames.device
        )
        x_t = self.sde.add_noise(x0, t, noise)
        weight = self.time_weight(t)
        # Without o_i there is no change to diffuse: the z-only pass always diffuses the frames
        # (same t and ε), so it asks the adversary's question, how much z alone says about x_{i+1}.
        x_t_z = x_t if self.target == "frame" else self.sde.add_noise(future, t, noise)
        target_cond = self.output_target(x0, noise, t)
        target_z = target_cond if self.target == "frame" else self.output_target(future, noise, t)
        loss_cond = self._eps_loss(self.world_model(x_t, t, z, cond), target_cond, weight)
        if adversarial:
            eps_z = self.world_model(x_t_z, t, grad_reverse(z, delta), None)
            loss_zonly = self._eps_loss(eps_z, target_z, weight)
            loss = loss_cond + loss_zonly
        else:
            if measure_zonly:
                with torch.no_grad():
                    loss_zonly = self._eps_loss(self.world_model(x_t_z, t, z, None), target_z, weight)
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

    def output_target(self, x0: Tensor, noise: Tensor, t: Tensor) -> Tensor:
        """What the world model regresses for x_t = add_noise(x0, t, noise): ε, or v = sqrt(ᾱ) ε - σ x0."""
        if self.prediction == "eps":
            return noise
        mean = self.sde._expand(torch.exp(self.sde.log_mean_coeff(t)), x0)
        return mean * noise - self.sde._expand(self.sde.sigma(t), x0) * x0

    def eps_from_output(self, out: Tensor, x_t: Tensor, t: Tensor) -> Tensor:
        """The world model's output as ε̂ (the identity under ε-prediction; ε = sqrt(ᾱ) v + σ x_t)."""
        if self.prediction == "eps":
            return out
        mean = self.sde._expand(torch.exp(self.sde.log_mean_coeff(t)), x_t)
        return mean * out + self.sde._expand(self.sde.sigma(t), x_t) * x_t

    def time_weight(self, t: Tensor) -> Tensor | None:
        """Per-sample weight of the ε-MSE at times t (B,), or None for the plain mean."""
        if self.loss_weighting == "none":
            return None
        snr = self.sde.alpha(t) / self.sde.sigma(t).pow(2)
        return snr.clamp(max=self.min_snr_gamma) / snr

    @staticmethod
    def _eps_loss(eps: Tensor, noise: Tensor, weight: Tensor | None) -> Tensor:
        if weight is None:
            return F.mse_loss(eps.float(), noise.float())
        per_sample = (eps.float() - noise.float()).pow(2).flatten(1).mean(1)
        return (weight.to(per_sample.device) * per_sample).mean()

    def to_target(self, future: Tensor, first: Tensor) -> Tensor:
        """Frames (B, c, C, H, W) -> what the conditioned pass diffuses (the frames, or their scaled change)."""
        if self.target == "frame":
            return future
        return (future - first[:, None]) / self.residual_scale

    def from_target(self, x0: Tensor, first: Tensor | None) -> Tensor:
        """Inverse of `to_target` (`first=None`: a z-only sample, which is a frame), clamped to [-1, 1]."""
        if self.target == "residual" and first is not None:
            x0 = first[:, None] + self.residual_scale * x0
        return x0.clamp(-1.0, 1.0)

    @torch.no_grad()
    def predict(
        self,
        first: Tensor,
        z: Tensor,
        num_steps: int = 50,
        generator: torch.Generator | None = None,
        with_cond: bool = True,
        noise: Tensor | None = None,
        sampler: str | None = None,
    ) -> Tensor:
        """One chunk: first (B, C, H, W), z (B, c, latent) with c <= max_actions -> frames (B, c, C, H, W) in [-1, 1].

        `with_cond=False` is the z-only prediction (the leakage meter). Noise is drawn from
        `generator` unless given, so the result is deterministic for a seeded generator. `sampler`
        (None = `self.sampler`) names the ODE solver; `num_steps` counts its steps.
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
            return self.eps_from_output(self.world_model(x, t, z, cond), x, t)

        solver = self.sampler if sampler is None else sampler
        return self.from_target(sample(eps_fn, self.sde, noise, solver, num_steps=num_steps), cond)

    @torch.no_grad()
    def rollout(
        self,
        first: Tensor,
        z: Tensor,
        num_steps: int = 50,
        generator: torch.Generator | None = None,
        sampler: str | None = None,
    ) -> Tensor:
        """Any length L: chunks of max_actions latents, each conditioned on the last generated frame.

        first (B, C, H, W), z (B, L, latent) -> (B, L, C, H, W).
        """
        if z.dim() != 3 or z.shape[1] < 1:
            raise ValueError(f"rollout needs latents of shape (B, L>=1, latent_dim), got {tuple(z.shape)}")
        chunks, current = [], first
        for start in range(0, z.shape[1], self.max_actions):
            chunk = self.predict(
                current, z[:, start : start + self.max_actions], num_steps, generator, sampler=sampler
            )
            chunks.append(chunk)
            current = chunk[:, -1]
        return torch.cat(chunks, dim=1)
