"""The fresh z-only decoder meter on latents with known answers: a z that names the next frame is read, a z
independent of it is not, only the world model trains, and the shuffle never hands a pair its own latent."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from lerobot_claw import (
    CLAW,
    VPSDE,
    LatentActionModel,
    UViT,
    other_pair_index,
    score_zonly_decoder,
    train_zonly_decoder,
)


def fresh_claw(seed: int) -> CLAW:
    torch.manual_seed(seed)
    lam = LatentActionModel(image_size=8, patch_size=4, dim=32, depth=1, heads=2, latent_dim=8)
    # The demo recipe's z path and output (adaLN by z, v-prediction): a tiny decoder learns in seconds.
    wm = UViT(image_size=8, patch_size=4, dim=32, depth=2, heads=2, latent_dim=8, max_actions=1, action_conditioning="adaln")
    return CLAW(lam, wm, VPSDE(), prediction="v")


def four_frames(n: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    """n frames (n, 3, 8, 8) in [-1, 1], each one of four very different images, and each frame's class."""
    g = torch.Generator().manual_seed(seed)
    cls = torch.randint(4, (n,), generator=g)
    base = torch.full((4, 3, 8, 8), -1.0)
    base[0, 0], base[1, 1], base[2, :, :4], base[3, :, :, 4:] = 1.0, 1.0, 1.0, 1.0
    return base[cls], cls


def test_a_latent_that_names_the_next_frame_is_read_and_an_unrelated_one_is_not():
    frames, cls = four_frames(160, seed=0)
    named = F.one_hot(cls, 8).float()  # unit norm: the class's axis
    unrelated = F.normalize(torch.randn(160, 8, generator=torch.Generator().manual_seed(1)), dim=-1)
    train, test = slice(0, 120), slice(120, 160)
    results = {}
    for name, z in (("named", named), ("unrelated", unrelated)):
        model = train_zonly_decoder(fresh_claw(0), z[train], frames[train], steps=80, batch_size=32, lr=3e-3, seed=0)
        results[name] = score_zonly_decoder(model, z[test], frames[test], num_steps=8, seed=0)
    named, unrelated = results["named"], results["unrelated"]
    assert named["loss_gain"] > 0.5 and named["leak_psnr"] > 2.0, named
    assert abs(unrelated["loss_gain"]) < 0.1 and abs(unrelated["leak_psnr"]) < 0.5, unrelated
    for r in results.values():
        assert r["leak_psnr"] == pytest.approx(r["psnr_true"] - r["psnr_shuffled"])
        assert r["loss_gain"] == pytest.approx(1 - r["loss_true"] / r["loss_shuffled"])


def test_only_the_world_model_trains_and_a_seed_repeats_the_run():
    frames, cls = four_frames(40, seed=2)
    z = F.one_hot(cls, 8).float()
    model = fresh_claw(3)
    lam_before = [p.clone() for p in model.lam.parameters()]
    wm_before = [p.clone() for p in model.world_model.parameters()]
    steps = []
    train_zonly_decoder(model, z, frames, steps=5, batch_size=8, lr=1e-3, seed=4, progress=steps.append)
    assert steps == [1, 2, 3, 4, 5] and not model.training
    assert all(torch.equal(a, b) for a, b in zip(lam_before, model.lam.parameters(), strict=True))
    assert any(not torch.equal(a, b) for a, b in zip(wm_before, model.world_model.parameters(), strict=True))
    again = train_zonly_decoder(fresh_claw(3), z, frames, steps=5, batch_size=8, lr=1e-3, seed=4)
    for a, b in zip(model.world_model.parameters(), again.world_model.parameters(), strict=True):
        torch.testing.assert_close(a, b)
    # It trains under a caller's no_grad too (claw-diagnose measures inside one).
    with torch.no_grad():
        train_zonly_decoder(fresh_claw(3), z, frames, steps=1, batch_size=8, lr=1e-3)


def test_the_shuffle_gives_every_pair_another_pairs_latent_and_bad_shapes_are_named():
    for n in (2, 3, 7, 50):
        for seed in range(20):
            idx = other_pair_index(n, torch.Generator().manual_seed(seed))
            assert idx.shape == (n,) and bool((idx != torch.arange(n)).all()) and int(idx.max()) < n
    with pytest.raises(ValueError, match="at least 2 pairs"):
        other_pair_index(1, torch.Generator())
    frames, cls = four_frames(8, seed=0)
    with pytest.raises(ValueError, match=r"latents must be \(N, latent_dim\)"):
        train_zonly_decoder(fresh_claw(0), F.one_hot(cls, 8).float()[:5], frames, steps=1, batch_size=2, lr=1e-3)
    with pytest.raises(ValueError, match="steps >= 1"):
        train_zonly_decoder(fresh_claw(0), F.one_hot(cls, 8).float(), frames, steps=0, batch_size=2, lr=1e-3)
