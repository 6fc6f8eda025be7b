"""The meters of `diagnostics.py` against stand-in world models whose behaviour is known: one that
follows its latents (controllable), one that leaks the future frame through z, one that collapsed."""

from __future__ import annotations

import pytest
import torch

from lerobot_policy_claw.claw.diagnostics import (
    LATENT_METERS,
    SAMPLING_METERS,
    latent_spread,
    meter_summary,
    per_sample_psnrs,
)


class StandInModel:
    """encode: clip k gets the one-hot latent e_k; predict: clip k's true future when given e_k.

    `leaky` also reproduces it without o_i (z alone carries the frames); otherwise the z-only pass
    returns grey. Latents that are no one-hot (random ones) give o_i repeated (no control).
    """

    def __init__(self, clips: torch.Tensor, leaky: bool):
        self.clips, self.leaky = clips, leaky

    def encode(self, clip: torch.Tensor) -> torch.Tensor:
        b, t = clip.shape[:2]
        z = torch.zeros(b, t - 1, 8)
        z[torch.arange(b), :, torch.arange(b)] = 1.0
        return z

    def predict(self, first, z, num_steps, with_cond, noise):
        assert noise.shape == self.clips[:, 1:].shape  # one shared initial noise per clip
        if not with_cond and not self.leaky:
            return torch.zeros_like(noise)
        known = z[:, 0].max(dim=-1).values > 0.99
        future = self.clips[z[:, 0].argmax(dim=-1).clamp(max=len(self.clips) - 1), 1:]  # used where known
        copy = first[:, None].expand_as(future)
        return torch.where(known[:, None, None, None, None], future, copy)


def clips(b: int = 4) -> torch.Tensor:
    return torch.rand(b, 3, 3, 8, 8, generator=torch.Generator().manual_seed(0)) * 2 - 1


def test_controllable_model_has_high_delta_psnr_and_no_leakage():
    c = clips()
    m = meter_summary(per_sample_psnrs(StandInModel(c, leaky=False), c, num_steps=1))
    assert set(m) == {*SAMPLING_METERS, *LATENT_METERS}
    assert m["psnr_rollout"] > 100  # exact future
    assert m["psnr_random"] == pytest.approx(m["psnr_copy_first"])  # random latents: no control
    assert m["delta_psnr"] > 80
    assert m["leakage_psnr"] == pytest.approx(0.0)
    # 8 latents (4 clips x 2 transitions): 4 orthogonal directions, and only the 4 same-clip pairs
    # of the 28 pairs have cosine 1.
    assert m["latent_effective_rank"] == pytest.approx(4.0, rel=1e-4)
    assert m["latent_mean_cosine"] == pytest.approx(4 / 28, abs=1e-6)


def test_leaky_model_shows_positive_leakage():
    c = clips()
    m = meter_summary(per_sample_psnrs(StandInModel(c, leaky=True), c, num_steps=1))
    assert m["psnr_zonly"] > 100  # z alone reproduces this clip's frames
    assert m["psnr_zonly_shuffled"] < 20  # another clip's z reproduces another clip's frames
    assert m["leakage_psnr"] > 80


def test_collapsed_latents_have_rank_one_and_cosine_one():
    z = torch.nn.functional.normalize(torch.ones(16, 32), dim=-1)
    spread = latent_spread(z)
    assert spread["latent_effective_rank"] == pytest.approx(1.0, abs=1e-4)
    assert spread["latent_mean_cosine"] == pytest.approx(1.0, abs=1e-6)
    assert spread["latent_norm"] == pytest.approx(1.0)
