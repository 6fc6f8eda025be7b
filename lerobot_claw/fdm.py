"""A deterministic forward-dynamics world model: the decoder of LAPO and of AdaWorld's stage 1.

`DeterministicFDM` is a `CLAW` whose U-ViT is used as a one-shot predictor instead of a denoiser:
it is fed zeros in place of the noisy frames at t = 1 and its output is read as the target itself
(the frames, or their scaled change under `target="residual"`), trained by the MSE to the true
target. Same network, same mask (frame j sees o_i and z_1..z_j only), same LAM wrapper interface as
CLAW, so encode / predict / rollout and every meter work unchanged; `predict` ignores the noise,
the generator, the solver and the step count (one network call per chunk). There is no z-only pass:
`loss_zonly` is NaN. The LAM's bottleneck term (VQ commitment, β-KL; the wrapper's `last_aux["loss"]`)
is added to the loss.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F  # noqa: N812
from torch import Tensor

from .claw import CLAW
from .lam_view import shift_clips
from .metrics import mean_pairwise_cosine


class DeterministicFDM(CLAW):
    deterministic = True

    def fdm(self, first: Tensor, z: Tensor, with_cond: bool = True) -> Tensor:
        """One call: first (B, C, H, W), z (B, c, latent) -> the predicted target (B, c, C, H, W)."""
        b, c = z.shape[:2]
        wm = self.world_model
        zeros = first.new_zeros(b, c, wm.in_channels, wm.image_size, wm.image_size)
        t = torch.ones(b, device=first.device, dtype=first.dtype)
        return wm(zeros, t, z, first if with_cond else None)

    def training_loss(
        self,
        frames: Tensor,
        delta: float = 0.0,
        adversarial: bool = False,
        generator: torch.Generator | None = None,
        measure_zonly: bool = True,
        lam_shift: int = 0,
    ) -> dict[str, Tensor]:
        """frames (B, c+1, C, H, W) -> loss = MSE(FDM(o_i, z), target) + the LAM's bottleneck term.

        `delta`, `adversarial` and `measure_zonly` are accepted for CLAW's signature and ignored (no
        adversarial pass); `lam_shift` (and `generator`, its offsets) shifts the LAM's view as in CLAW."""
        self._check_clip(frames)
        c = frames.shape[1] - 1
        if c > self.max_actions:
            raise ValueError(
                f"clip has {c} transitions but the world model takes at most max_actions={self.max_actions}"
            )
        z = self.encode(shift_clips(frames, lam_shift, generator))
        aux = dict(getattr(self.lam, "last_aux", {}) or {})
        first = frames[:, 0]
        target = self.to_target(frames[:, 1:], first)
        loss_pred = F.mse_loss(self.fdm(first, z).float(), target.float())
        bottleneck = aux.pop("loss", None)
        loss = loss_pred if bottleneck is None else loss_pred + bottleneck
        with torch.no_grad():
            zf = z.detach().flatten(0, 1)
            extras = {
                "z_norm": zf.norm(dim=-1).mean(),
                "z_pairwise_cos": mean_pairwise_cosine(zf),
                "delta": torch.zeros((), device=frames.device),
                "loss_latent": bottleneck.detach() if bottleneck is not None else torch.zeros((), device=frames.device),
            }
            extras.update({k: v.detach().float() for k, v in aux.items() if k != "indices"})
        nan = torch.full((), float("nan"), device=frames.device)
        return {"loss": loss, "loss_cond": loss_pred, "loss_zonly": nan, **extras}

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
        """One chunk, deterministically: (B, C, H, W), (B, c, latent) -> frames (B, c, C, H, W) in [-1, 1].

        `with_cond=False` runs the network without o_i, a pass no loss ever trained (the meters report
        NaN for it on a deterministic model)."""
        if z.shape[1] > self.max_actions:
            raise ValueError(
                f"predict takes at most max_actions={self.max_actions} latents; use rollout for {z.shape[1]}"
            )
        cond = first if with_cond else None
        return self.from_target(self.fdm(first, z, with_cond), cond)
