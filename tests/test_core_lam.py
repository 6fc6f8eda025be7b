"""Latent action model: unit-norm latents that depend on both frames."""

from __future__ import annotations

import pytest
import torch

from lerobot_claw import LatentActionModel


def tiny_lam() -> LatentActionModel:
    torch.manual_seed(0)
    return LatentActionModel(image_size=8, patch_size=4, dim=32, depth=2, heads=2, latent_dim=5).eval()


def test_unit_norm_and_shape():
    lam = tiny_lam()
    a, b = torch.rand(6, 3, 8, 8) * 2 - 1, torch.rand(6, 3, 8, 8) * 2 - 1
    z = lam(a, b)
    assert z.shape == (6, 5) and z.dtype == torch.float32
    torch.testing.assert_close(z.norm(dim=-1), torch.ones(6))
    with torch.autocast("cpu", dtype=torch.bfloat16):
        zb = lam(a, b)
    torch.testing.assert_close(zb.norm(dim=-1), torch.ones(6))


def test_depends_on_both_frames_and_their_order():
    lam = tiny_lam()
    a, b = torch.rand(3, 3, 8, 8) * 2 - 1, torch.rand(3, 3, 8, 8) * 2 - 1
    z = lam(a, b)
    assert not torch.allclose(z, lam(a + 0.5, b), atol=1e-5)
    assert not torch.allclose(z, lam(a, b + 0.5), atol=1e-5)
    assert not torch.allclose(z, lam(b, a), atol=1e-5)  # the temporal embedding tells the frames apart


def test_bad_geometry_is_reported():
    with pytest.raises(ValueError, match="divisible"):
        LatentActionModel(image_size=30, patch_size=4)
    with pytest.raises(ValueError, match="resize"):
        tiny_lam()(torch.zeros(1, 3, 16, 16), torch.zeros(1, 3, 16, 16))
