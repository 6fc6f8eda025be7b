"""The CPU-recipe options of lerobot_claw (docs/reference/model.md, "The CPU recipe's options"): each one
does what its docstring says, and its default is the paper's behaviour."""

from __future__ import annotations

import pytest
import torch

from lerobot_claw import CLAW, VPSDE, LatentActionModel, UViT
from lerobot_claw.transformer import patchify

SIZE, PATCH = 8, 4


def tiny_lam(**kw) -> LatentActionModel:
    return LatentActionModel(image_size=SIZE, patch_size=PATCH, dim=16, depth=1, heads=2, latent_dim=8, **kw)


def tiny_wm(**kw) -> UViT:
    return UViT(image_size=SIZE, patch_size=PATCH, dim=16, depth=2, heads=2, latent_dim=8, max_actions=3, **kw)


def frames(*shape: int, seed: int = 0) -> torch.Tensor:
    return torch.rand(*shape, generator=torch.Generator().manual_seed(seed)) * 2 - 1


def test_fusion_tokens_embed_both_patches_and_their_difference():
    torch.manual_seed(0)
    lam = tiny_lam(tokens="fusion")
    a, b = frames(2, 3, SIZE, SIZE), frames(2, 3, SIZE, SIZE, seed=1)
    assert lam.patch_embed.in_features == 3 * PATCH * PATCH * 3 and lam.pos_temporal.shape[1] == 1
    seen = {}
    lam.patch_embed.register_forward_hook(lambda mod, inp, out: seen.update(x=inp[0]))
    z = lam(a, b)
    expected = patchify(torch.cat([a, b, b - a], dim=1), PATCH)  # one token per place, 9 channels
    assert torch.equal(seen["x"][:, 0], expected)
    assert z.shape == (2, 8) and torch.allclose(z.norm(dim=-1), torch.ones(2))
    with pytest.raises(ValueError, match="tokens must be one of"):
        tiny_lam(tokens="joint")


def test_lam_without_spatial_position_is_blind_to_where_patches_are():
    torch.manual_seed(0)
    a, b = frames(1, 3, SIZE, SIZE), frames(1, 3, SIZE, SIZE, seed=1)

    def swap_patches(x: torch.Tensor) -> torch.Tensor:  # exchange the top-left and bottom-right patches
        y = x.clone()
        y[..., :PATCH, :PATCH], y[..., PATCH:, PATCH:] = x[..., PATCH:, PATCH:], x[..., :PATCH, :PATCH]
        return y

    blind, sighted = tiny_lam(tokens="fusion", spatial_position=False), tiny_lam(tokens="fusion")
    blind.eval(), sighted.eval()
    assert torch.allclose(blind(a, b), blind(swap_patches(a), swap_patches(b)), atol=1e-6)
    assert not torch.allclose(sighted(a, b), sighted(swap_patches(a), swap_patches(b)), atol=1e-3)


def test_batch_l2_latents_cannot_collapse():
    torch.manual_seed(0)
    lam = tiny_lam(latent_norm="batch_l2")
    with torch.no_grad():  # a head that maps everything to one direction plus a tiny wiggle
        lam.head[-1].weight.mul_(1e-3)
        lam.head[-1].bias.fill_(1.0)
    a, b = frames(16, 3, SIZE, SIZE), frames(16, 3, SIZE, SIZE, seed=1)
    z_bn = lam(a, b)
    lam.batch_norm = None
    z_l2 = lam(a, b)
    assert torch.allclose(z_bn.norm(dim=-1), torch.ones(16), atol=1e-5)
    cos = lambda z: float((z @ z.T).mean().detach())  # noqa: E731
    assert cos(z_l2) > 0.99 and cos(z_bn) < 0.2, (cos(z_l2), cos(z_bn))


def test_adaln_keeps_the_mask_rule_and_starts_as_the_token_model():
    torch.manual_seed(0)
    x, t, z, cond = frames(2, 3, 3, SIZE, SIZE), torch.rand(2), torch.randn(2, 3, 8), frames(2, 3, SIZE, SIZE, seed=3)
    torch.manual_seed(0)
    plain = tiny_wm(zero_init_output=False)
    torch.manual_seed(0)
    ada = tiny_wm(zero_init_output=False, action_conditioning="adaln")
    assert torch.equal(plain(x, t, z, cond), ada(x, t, z, cond)), "zero-initialised modulation = token model"
    for lin in ada.modulation:
        torch.nn.init.normal_(lin.weight, std=0.2)
    z2 = z.clone()
    z2[:, 2] += 1.0
    out, out2 = ada(x, t, z, cond), ada(x, t, z2, cond)
    assert torch.equal(out[:, :2], out2[:, :2]), "frames 1-2 must not see z_3"
    assert not torch.allclose(out[:, 2], out2[:, 2])
    assert not torch.allclose(out[:, 2], plain(x, t, z, cond)[:, 2])


def tiny_claw(**kw) -> CLAW:
    torch.manual_seed(0)
    return CLAW(tiny_lam(), tiny_wm(zero_init_output=False), VPSDE(), **kw)


def test_residual_target_diffuses_the_change_and_the_zonly_pass_the_frames(monkeypatch):
    model = tiny_claw(target="residual", residual_scale=0.5)
    clip = frames(2, 3, 3, SIZE, SIZE)
    seen = []
    forward = model.world_model.forward
    monkeypatch.setattr(model.world_model, "forward", lambda x_t, t, z, cond: seen.append((x_t, t, cond)) or forward(x_t, t, z, cond))
    gen = torch.Generator().manual_seed(0)
    model.training_loss(clip, delta=0.5, generator=gen)
    gen = torch.Generator().manual_seed(0)
    t = model.sde.sample_time(2, generator=gen)
    noise = torch.randn(clip[:, 1:].shape, generator=gen)
    (x_cond, t_cond, c1), (x_z, t_z, c2) = seen
    change = (clip[:, 1:] - clip[:, :1]) / 0.5
    assert torch.allclose(x_cond, model.sde.add_noise(change, t, noise), atol=1e-6) and c1 is not None
    assert torch.allclose(x_z, model.sde.add_noise(clip[:, 1:], t, noise), atol=1e-6) and c2 is None
    assert torch.equal(t_cond, t_z)
    # predict adds o_i back to a conditioned sample, and a z-only sample is a frame already.
    x0 = frames(2, 2, 3, SIZE, SIZE, seed=5) * 0.1
    assert torch.allclose(model.from_target(x0, clip[:, 0]), (clip[:, :1] + 0.5 * x0).clamp(-1, 1))
    assert torch.equal(model.from_target(x0, None), x0)
    assert torch.allclose(model.to_target(clip[:, 1:], clip[:, 0]), change)


def test_v_prediction_targets_and_sampler_conversion():
    model = tiny_claw(prediction="v")
    x0, noise, t = frames(3, 2, 3, SIZE, SIZE), torch.randn(3, 2, 3, SIZE, SIZE), torch.rand(3)
    a = torch.exp(model.sde.log_mean_coeff(t)).view(-1, 1, 1, 1, 1)
    s = model.sde.sigma(t).view(-1, 1, 1, 1, 1)
    v = model.output_target(x0, noise, t)
    assert torch.allclose(v, a * noise - s * x0, atol=1e-6)
    x_t = model.sde.add_noise(x0, t, noise)
    assert torch.allclose(model.eps_from_output(v, x_t, t), noise, atol=1e-5)  # exact v gives exact ε
    eps_model = tiny_claw()
    assert torch.equal(eps_model.output_target(x0, noise, t), noise) and torch.equal(eps_model.eps_from_output(v, x_t, t), v)


def test_min_snr_weights_and_defaults():
    model = tiny_claw(loss_weighting="min_snr", min_snr_gamma=5.0)
    t = torch.tensor([0.01, 0.5, 0.99])
    snr = model.sde.alpha(t) / model.sde.sigma(t) ** 2
    assert torch.allclose(model.time_weight(t), torch.minimum(snr, torch.tensor(5.0)) / snr)
    assert float(model.time_weight(t)[0]) < 0.1 and float(model.time_weight(t)[2]) == pytest.approx(1.0)
    paper = tiny_claw()
    assert (paper.target, paper.prediction, paper.loss_weighting) == ("frame", "eps", "none")
    assert paper.time_weight(t) is None
    for bad in ({"target": "delta"}, {"prediction": "x0"}, {"loss_weighting": "snr"}, {"residual_scale": 0.0}):
        with pytest.raises(ValueError):
            tiny_claw(**bad)
