"""U-ViT world model: the structured causal mask holds exactly, and the long skips are wired as in U-ViT."""

from __future__ import annotations

import pytest
import torch

from lerobot_claw import UViT, set_attention_kernel, structured_causal_mask


@pytest.fixture(params=["sdpa", "matmul"])
def kernel(request):
    """Runs a test under both attention kernels (the default "auto" picks per device and grad mode)."""
    set_attention_kernel(request.param)
    yield request.param
    set_attention_kernel("auto")


def tiny_uvit(**kw) -> UViT:
    # zero_init_output=False: the default zero head makes every output 0 at init, which would make
    # the "does reach" checks below fail and the "does not reach" checks vacuous.
    kw.setdefault("zero_init_output", False)
    torch.manual_seed(0)
    return UViT(
        image_size=8, patch_size=4, dim=32, depth=4, heads=2, latent_dim=6, max_actions=4, **kw
    ).eval()


def inputs(b: int = 2, c: int = 4, seed: int = 1):
    g = torch.Generator().manual_seed(seed)
    return (
        torch.randn(b, c, 3, 8, 8, generator=g),
        torch.rand(b, generator=g),
        torch.randn(b, c, 6, generator=g),
        torch.randn(b, 3, 8, 8, generator=g),
    )


@pytest.mark.parametrize("with_cond", [True, False])
def test_later_actions_and_frames_do_not_reach_earlier_frames(with_cond, kernel):
    model = tiny_uvit()
    x, t, z, cond = inputs()
    cond = cond if with_cond else None
    base = model(x, t, z, cond)
    for j in range(4):  # perturb everything from transition j+1 on; frames 0..j must be bit-identical
        z2, x2 = z.clone(), x.clone()
        z2[:, j + 1 :] += 5.0
        x2[:, j + 1 :] = torch.randn_like(x2[:, j + 1 :]) * 3
        out = model(x2, t, z2, cond)
        assert torch.equal(out[:, : j + 1], base[:, : j + 1]), (
            f"frames <= {j} changed (with_cond={with_cond})"
        )
        if j < 3:
            assert not torch.allclose(out[:, j + 1 :], base[:, j + 1 :]), "later frames must see their inputs"


@pytest.mark.parametrize("with_cond", [True, False])
def test_earlier_action_changes_every_later_frame(with_cond, kernel):
    model = tiny_uvit()
    x, t, z, cond = inputs()
    cond = cond if with_cond else None
    base = model(x, t, z, cond)
    z2 = z.clone()
    z2[:, 0] += 1.0
    out = model(x, t, z2, cond)
    for j in range(4):
        assert not torch.allclose(out[:, j], base[:, j]), f"frame {j} ignores the first action"


def test_cond_frame_reaches_targets_and_z_only_pass_ignores_it():
    model = tiny_uvit()
    x, t, z, cond = inputs()
    assert not torch.allclose(model(x, t, z, cond), model(x, t, z, cond + 1.0))
    assert not torch.allclose(model(x, t, z, cond), model(x, t, z, None))


def test_mask_layout_matches_the_documented_rules():
    c, n = 3, 2
    m = structured_causal_mask(c, n, with_cond=True)
    assert m.shape == (1 + c + n + c * n,) * 2 and m.dtype == torch.bool
    t, acts, cond = 0, [1, 2, 3], [4, 5]
    frame = {j: [6 + 2 * (j - 1), 7 + 2 * (j - 1)] for j in (1, 2, 3)}
    assert m[t].nonzero().flatten().tolist() == [t]
    assert m[acts[1]].nonzero().flatten().tolist() == [t, 1, 2]
    assert m[cond[0]].nonzero().flatten().tolist() == [t, *cond]
    assert m[frame[2][0]].nonzero().flatten().tolist() == [t, 1, 2, *cond, *frame[2]]
    m0 = structured_causal_mask(c, n, with_cond=False)
    assert m0.shape == (1 + c + c * n,) * 2
    assert m0[1 + c].nonzero().flatten().tolist() == [0, 1, 1 + c, 2 + c]  # frame 1: t, z_1, its own 2 tokens


def test_long_skip_count_and_shapes():
    model = UViT(image_size=8, patch_size=4, dim=32, depth=6, heads=2, latent_dim=6, zero_init_output=False)
    assert model.num_skips == 3 == len(model.in_blocks) == len(model.out_blocks)
    for block in model.out_blocks:
        assert isinstance(block.skip_linear, torch.nn.Linear) and block.skip_linear.in_features == 2 * 32
    assert all(b.skip_linear is None for b in model.in_blocks) and model.mid_block.skip_linear is None


def test_skips_carry_signal():
    # Zeroing the half of each skip_linear that reads the in-block output must change the output.
    model = tiny_uvit()
    x, t, z, cond = inputs()
    base = model(x, t, z, cond)
    with torch.no_grad():
        for block in model.out_blocks:
            block.skip_linear.weight[:, 32:] = 0
    assert not torch.allclose(model(x, t, z, cond), base)


def test_shapes_dtype_and_bad_inputs():
    model = tiny_uvit()
    x, t, z, cond = inputs(c=2)
    out = model(x, t, z, cond)
    assert out.shape == x.shape and torch.isfinite(out).all()
    with torch.autocast("cpu", dtype=torch.bfloat16):
        assert model(x, t, z, cond).shape == x.shape
    with pytest.raises(ValueError, match="max_actions"):
        model(torch.randn(1, 5, 3, 8, 8), torch.rand(1), torch.randn(1, 5, 6), None)
    with pytest.raises(ValueError, match="resize"):
        model(torch.randn(1, 2, 3, 16, 16), torch.rand(1), torch.randn(1, 2, 6), None)
    with pytest.raises(ValueError, match="divisible"):
        UViT(image_size=10, patch_size=4)


@pytest.mark.parametrize("with_cond", [True, False])
def test_block_sparse_attention_equals_dense_masked_attention(with_cond, kernel):
    fast = tiny_uvit()
    dense = tiny_uvit(attention="dense")
    dense.load_state_dict(fast.state_dict())
    for c in (1, 3, 4):
        x, t, z, cond = inputs(c=c)
        cond = cond if with_cond else None
        torch.testing.assert_close(fast(x, t, z, cond), dense(x, t, z, cond), atol=1e-4, rtol=1e-4)


@pytest.mark.parametrize("with_cond", [True, False])
def test_block_sparse_gradients_equal_dense_sdpa_gradients(with_cond, kernel):
    # The training path (block-sparse, in-place masked softmax and its in-place backward under the
    # matmul kernel) must give the gradients of the dense mask run through torch's SDPA, for the
    # parameters and for z (the LAM's only signal).
    fast = tiny_uvit()
    dense = tiny_uvit(attention="dense")
    dense.load_state_dict(fast.state_dict())
    x, t, z, cond = inputs(c=3)
    cond = cond if with_cond else None
    grads = []
    for model, k in ((fast, kernel), (dense, "sdpa")):
        set_attention_kernel(k)
        zz = z.clone().requires_grad_()
        model.zero_grad()
        model(x, t, zz, cond).square().mean().backward()
        grads.append([zz.grad, *(p.grad for p in model.parameters())])
    for a, b in zip(*grads, strict=True):
        torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-4)


def test_dense_path_also_keeps_the_mask_property(kernel):
    model = tiny_uvit(attention="dense")
    x, t, z, cond = inputs()
    base = model(x, t, z, cond)
    z2, x2 = z.clone(), x.clone()
    z2[:, 2:] += 5.0
    x2[:, 2:] *= -3.0
    assert torch.equal(model(x2, t, z2, cond)[:, :2], base[:, :2])


def test_attention_kernels_agree_and_auto_picks_per_mode(monkeypatch):
    import lerobot_claw.transformer as transformer
    import lerobot_claw.uvit as uvit
    from lerobot_claw.transformer import resolve_kernel

    model = tiny_uvit()
    x, t, z, cond = inputs()
    set_attention_kernel("sdpa")
    ref = model(x, t, z, cond)
    set_attention_kernel("matmul")
    try:
        matmul = model(x, t, z, cond)
        torch.testing.assert_close(matmul, ref, atol=1e-5, rtol=1e-5)
    finally:
        set_attention_kernel("auto")
    with pytest.raises(ValueError, match="attention kernel"):
        set_attention_kernel("flash")

    # "auto", run: which kernel each attention call takes, counted at the two kernels themselves.
    calls = {"sdpa": 0, "matmul": 0}
    sdpa, softmax = torch.nn.functional.scaled_dot_product_attention, transformer.masked_softmax_

    def counted_sdpa(*args, **kwargs):
        calls["sdpa"] += 1
        return sdpa(*args, **kwargs)

    def counted_softmax(*args, **kwargs):  # the matmul path's softmax (dense and block-sparse)
        calls["matmul"] += 1
        return softmax(*args, **kwargs)

    monkeypatch.setattr(torch.nn.functional, "scaled_dot_product_attention", counted_sdpa)
    monkeypatch.setattr(transformer, "masked_softmax_", counted_softmax)
    monkeypatch.setattr(uvit, "masked_softmax_", counted_softmax, raising=False)
    # Sampling / evaluation on CPU (no backward to follow): the fused SDPA kernel only, same output.
    with torch.no_grad():
        out = model(x, t, z, cond)
    assert calls["sdpa"] > 0 and calls["matmul"] == 0, calls
    assert torch.equal(out, ref)
    # A training forward on CPU (grads enabled, parameters require them): bmm + softmax only.
    calls.update(sdpa=0, matmul=0)
    out = model(x, t, z, cond)
    assert calls["matmul"] > 0 and calls["sdpa"] == 0, calls
    assert torch.equal(out, matmul)
    out.square().mean().backward()
    assert all(p.grad is not None for p in model.parameters())
    # On an accelerator SDPA is picked for training too (device type only; meta tensors need no GPU).
    on = {d: torch.zeros(1, 1, 2, 4, device=d, requires_grad=True) for d in ("cpu", "meta")}
    assert resolve_kernel(*[on["cpu"]] * 3) == "matmul" and resolve_kernel(*[on["meta"]] * 3) == "sdpa"
    with torch.no_grad():
        assert resolve_kernel(*[on["cpu"]] * 3) == "sdpa"


def test_default_output_layer_starts_at_zero():
    # U-ViT/DiT-style: a fresh world model predicts ε̂ = 0 everywhere, and the final conv is the identity.
    torch.manual_seed(0)
    model = UViT(image_size=8, patch_size=4, dim=32, depth=2, heads=2, latent_dim=6, max_actions=4)
    x, t, z, cond = inputs()
    assert torch.equal(model(x, t, z, cond), torch.zeros_like(x))
    img = torch.randn(2, 3, 8, 8)
    assert torch.equal(model.final_layer(img), img)


@pytest.mark.parametrize("module", ["uvit", "lam"])
def test_mimetic_init_ties_query_to_key_and_value_output_to_minus_identity(module):
    from lerobot_claw import LatentActionModel

    torch.manual_seed(0)
    common = {"image_size": 8, "patch_size": 4, "dim": 32, "depth": 2, "heads": 4, "latent_dim": 6}
    model = UViT(**common) if module == "uvit" else LatentActionModel(**common)
    attns = [m for m in model.modules() if m.__class__.__name__ == "Attention"]
    assert len(attns) == (3 if module == "uvit" else 2)
    for attn in attns:
        w, d = attn.qkv.weight, 32
        assert torch.equal(w[:d], w[d : 2 * d])  # W_q = W_k: q·k is a similarity from step 0
        torch.testing.assert_close(attn.proj.weight @ w[2 * d :], -torch.eye(d), atol=1e-5, rtol=0)
    assert 0.8 < float(model.pos_spatial.detach().std()) < 1.2  # unit-scale spatial code
    vit = UViT(**common, init="vit") if module == "uvit" else LatentActionModel(**common, init="vit")
    assert float(vit.pos_spatial.detach().std()) < 0.05
    qkv = next(m for m in vit.modules() if m.__class__.__name__ == "Attention").qkv.weight
    assert not torch.equal(qkv[:32], qkv[32:64])
    with pytest.raises(ValueError, match="init scheme"):
        UViT(**common, init="kaiming")
