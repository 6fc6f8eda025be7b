"""CLAW joint model: the loss learns, the adversarial pass reverses only the LAM's gradient, rollouts chain chunks."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from claw_dataset_tools.synthetic import render_block_world
from lerobot_claw import CLAW, VPSDE, LatentActionModel, UViT, build_claw


def tiny_claw(image_size: int = 8, dim: int = 32, max_actions: int = 4) -> CLAW:
    # zero_init_output=False: an untrained net whose output depends on its inputs, so the wiring
    # and gradient checks below are not vacuous (the default zero head outputs 0 until step 1).
    torch.manual_seed(0)
    lam = LatentActionModel(image_size=image_size, patch_size=4, dim=dim, depth=2, heads=2, latent_dim=8)
    wm = UViT(
        image_size=image_size,
        patch_size=4,
        dim=dim,
        depth=2,
        heads=2,
        latent_dim=8,
        max_actions=max_actions,
        zero_init_output=False,
    )
    return CLAW(lam, wm, VPSDE())


def block_world_clips(n: int, length: int, size: int, seed: int) -> torch.Tensor:
    """(n, length, 3, size, size) clips in [-1, 1] from the project's synthetic block world."""
    rng = np.random.default_rng(seed)
    clips = [render_block_world(rng, length, size, hold=2).frames for _ in range(n)]
    x = torch.from_numpy(np.stack(clips)).permute(0, 1, 4, 2, 3).float()
    return x / 127.5 - 1.0


def test_encode_batches_pairs_and_keeps_unit_norm():
    model = tiny_claw()
    frames = torch.rand(3, 5, 3, 8, 8) * 2 - 1
    z = model.encode(frames)
    assert z.shape == (3, 4, 8)
    torch.testing.assert_close(z.norm(dim=-1), torch.ones(3, 4))
    torch.testing.assert_close(z[1, 2], model.lam(frames[1:2, 2], frames[1:2, 3])[0])


def test_training_loss_keys_and_bad_clip_length():
    model = tiny_claw(max_actions=2)
    out = model.training_loss(
        torch.rand(2, 3, 3, 8, 8) * 2 - 1, delta=0.5, generator=torch.Generator().manual_seed(0)
    )
    assert {"loss", "loss_cond", "loss_zonly", "z_norm", "z_pairwise_cos", "delta"} <= set(out)
    torch.testing.assert_close(out["loss"], out["loss_cond"] + out["loss_zonly"])
    no_adv = model.training_loss(torch.rand(2, 3, 3, 8, 8) * 2 - 1, delta=0.5, adversarial=False)
    assert no_adv["loss_zonly"].grad_fn is None and torch.isfinite(no_adv["loss_zonly"])
    torch.testing.assert_close(no_adv["loss"], no_adv["loss_cond"])
    with pytest.raises(ValueError, match="max_actions"):
        model.training_loss(torch.rand(2, 4, 3, 8, 8), delta=0.5)


def test_adversarial_pass_reverses_only_the_lam_gradient():
    model = tiny_claw()
    frames = torch.rand(2, 3, 3, 8, 8) * 2 - 1
    delta = 0.7
    out = model.training_loss(frames, delta, generator=torch.Generator().manual_seed(5))
    out["loss_zonly"].backward()
    lam_adv = model.lam.patch_embed.weight.grad.clone()
    wm_adv = model.world_model.patch_embed.weight.grad.clone()
    model.zero_grad()
    # The same z-only loss with the same t and noise, without the gradient reversal.
    g = torch.Generator().manual_seed(5)
    t = model.sde.sample_time(2, generator=g)
    noise = torch.randn(frames[:, 1:].shape, generator=g)
    x_t = model.sde.add_noise(frames[:, 1:], t, noise)
    plain = F.mse_loss(model.world_model(x_t, t, model.encode(frames), None), noise)
    torch.testing.assert_close(plain, out["loss_zonly"])
    plain.backward()
    torch.testing.assert_close(lam_adv, -delta * model.lam.patch_embed.weight.grad)
    torch.testing.assert_close(wm_adv, model.world_model.patch_embed.weight.grad)
    assert lam_adv.abs().sum() > 0


def test_conditioned_pass_gradient_is_not_reversed():
    model = tiny_claw()
    frames = torch.rand(2, 3, 3, 8, 8) * 2 - 1
    on = model.training_loss(frames, 0.9, adversarial=True, generator=torch.Generator().manual_seed(1))
    on["loss_cond"].backward()
    g_on = model.lam.patch_embed.weight.grad.clone()
    model.zero_grad()
    off = model.training_loss(frames, 0.9, adversarial=False, generator=torch.Generator().manual_seed(1))
    off["loss_cond"].backward()
    torch.testing.assert_close(g_on, model.lam.patch_embed.weight.grad)


@pytest.fixture
def one_thread():
    """Tiny matmuls gain nothing from threads, and on a shared CPU OpenMP barriers can stall them badly."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def test_loss_falls_on_block_world(one_thread):
    torch.manual_seed(0)
    model = build_claw(
        "small",
        image_size=16,
        lam_dim=48,
        lam_depth=2,
        lam_heads=2,
        wm_dim=64,
        wm_depth=2,
        wm_heads=2,
        max_actions=2,
    )
    train = block_world_clips(64, 3, 16, seed=0)
    held_out = block_world_clips(16, 3, 16, seed=1)
    opt = torch.optim.AdamW(model.parameters(), lr=2e-3, weight_decay=0.0)

    def evaluate() -> float:
        with torch.no_grad():
            return float(
                model.training_loss(held_out, 0.0, generator=torch.Generator().manual_seed(0))["loss_cond"]
            )

    before = evaluate()
    g = torch.Generator().manual_seed(1)
    for step in range(40):
        batch = train[torch.randint(0, 64, (16,), generator=g)]
        loss = model.training_loss(batch, delta=0.1 * step / 40, generator=g)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
    after = evaluate()
    assert after < 0.75 * before, (before, after)


def test_predict_is_deterministic_and_z_only_differs():
    model = tiny_claw().eval()
    first = torch.rand(2, 3, 8, 8) * 2 - 1
    z = F.normalize(torch.randn(2, 3, 8), dim=-1)
    a = model.predict(first, z, num_steps=4, generator=torch.Generator().manual_seed(0))
    b = model.predict(first, z, num_steps=4, generator=torch.Generator().manual_seed(0))
    c = model.predict(first, z, num_steps=4, generator=torch.Generator().manual_seed(1))
    assert a.shape == (2, 3, 3, 8, 8) and torch.equal(a, b) and not torch.equal(a, c)
    assert a.min() >= -1 and a.max() <= 1
    zonly = model.predict(first, z, num_steps=4, generator=torch.Generator().manual_seed(0), with_cond=False)
    assert not torch.allclose(zonly, a)
    with pytest.raises(ValueError, match="rollout"):
        model.predict(first, torch.randn(2, 5, 8), num_steps=2)


def test_rollout_chains_chunks_on_generated_frames():
    model = tiny_claw(max_actions=4).eval()
    first = torch.rand(2, 3, 8, 8) * 2 - 1
    z = F.normalize(torch.randn(2, 10, 8), dim=-1)
    frames = model.rollout(first, z, num_steps=3, generator=torch.Generator().manual_seed(0))
    assert frames.shape == (2, 10, 3, 8, 8)
    g = torch.Generator().manual_seed(0)
    c1 = model.predict(first, z[:, :4], 3, g)
    c2 = model.predict(c1[:, -1], z[:, 4:8], 3, g)  # the second chunk starts from a generated frame
    c3 = model.predict(c2[:, -1], z[:, 8:], 3, g)
    assert torch.equal(frames, torch.cat([c1, c2, c3], dim=1))
    # Conditioning the second chunk on the real first frame instead gives a different continuation.
    g = torch.Generator().manual_seed(0)
    model.predict(first, z[:, :4], 3, g)
    assert not torch.allclose(model.predict(first, z[:, 4:8], 3, g), c2)


def test_grad_reverse_sits_between_the_lam_and_the_z_only_pass(monkeypatch):
    # Where the reversal sits in the whole loss: every LAM parameter gets g_cond - δ·g_zonly, every
    # world-model parameter g_cond + g_zonly (its z-only descent is not reversed), and z itself
    # receives the conditioned pass's gradient plus -δ times the z-only pass's.
    model = tiny_claw()
    frames = torch.rand(2, 3, 3, 8, 8) * 2 - 1
    delta = 0.4
    encoded = []
    encode = model.encode

    def keep_z(x):  # the LAM's output tensor, as the loss uses it
        z = encode(x)
        z.retain_grad()
        encoded.append(z)
        return z

    monkeypatch.setattr(model, "encode", keep_z)
    model.training_loss(frames, delta, generator=torch.Generator().manual_seed(5))["loss"].backward()
    lam, wm = list(model.lam.parameters()), list(model.world_model.parameters())
    got_lam, got_wm = [p.grad.clone() for p in lam], [p.grad.clone() for p in wm]
    got_z = encoded[0].grad.clone()
    monkeypatch.undo()
    model.zero_grad()

    # By hand, with the same t and noise and no reversal: the two passes' gradients separately.
    g = torch.Generator().manual_seed(5)
    t = model.sde.sample_time(2, generator=g)
    noise = torch.randn(frames[:, 1:].shape, generator=g)
    x_t = model.sde.add_noise(frames[:, 1:], t, noise)
    z = model.encode(frames)
    loss_cond = F.mse_loss(model.world_model(x_t, t, z, frames[:, 0]), noise)
    loss_zonly = F.mse_loss(model.world_model(x_t, t, z, None), noise)
    cond = torch.autograd.grad(loss_cond, [z, *lam, *wm], retain_graph=True, allow_unused=True)
    zonly = torch.autograd.grad(loss_zonly, [z, *lam, *wm], allow_unused=True)

    def split(grads):
        grads = [torch.zeros(()) if gr is None else gr for gr in grads]
        return grads[0], grads[1 : 1 + len(lam)], grads[1 + len(lam) :]

    (cz, clam, cwm), (zz, zlam, zwm) = split(cond), split(zonly)
    torch.testing.assert_close(got_z, cz - delta * zz)
    for got, c, zo in zip(got_lam, clam, zlam, strict=True):
        torch.testing.assert_close(got, c - delta * zo)
    for got, c, zo in zip(got_wm, cwm, zwm, strict=True):
        torch.testing.assert_close(got, c + zo)
    # Not vacuous: the z-only pass does reach the LAM, and reversing it changes the LAM's gradient.
    assert zz.abs().sum() > 0 and sum(float(zo.abs().sum()) for zo in zlam) > 0
    assert not torch.allclose(got_lam[0], clam[0] + zlam[0])
