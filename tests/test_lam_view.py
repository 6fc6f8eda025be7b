"""The LAM's shifted view (`--policy.lam_shift`, not in the paper): what the LAM and the world model see."""

from __future__ import annotations

import pytest
import torch
from test_claw_policy import CAM, clip_batch, tiny_config

from lerobot_claw import CLAW, VPSDE, LatentActionModel, UViT
from lerobot_claw.lam_view import shift_clips
from lerobot_policy_claw.claw.configuration_claw import ClawConfigError


def _hot_pixel_clips(b: int, t: int, size: int = 12) -> tuple[torch.Tensor, torch.Tensor]:
    """Clips whose frame j holds one bright pixel at a place that moves from frame to frame."""
    g = torch.Generator().manual_seed(3)
    where = torch.randint(3, size - 3, (b, t, 2), generator=g)
    frames = torch.zeros(b, t, 3, size, size)
    for k in range(b):
        for j in range(t):
            frames[k, j, :, where[k, j, 0], where[k, j, 1]] = 1.0
    return frames, where


def _hot_place(frame: torch.Tensor) -> tuple[int, int]:
    y, x = (frame[0] == frame[0].max()).nonzero()[0].tolist()
    return y, x


def test_every_frame_of_a_clip_moves_by_the_same_offset_within_bounds():
    frames, where = _hot_pixel_clips(b=64, t=3)
    out = shift_clips(frames, 2, torch.Generator().manual_seed(0))
    assert out.shape == frames.shape
    offsets = set()
    for k in range(len(frames)):
        moved = [tuple(a - b for a, b in zip(_hot_place(out[k, j]), where[k, j].tolist())) for j in range(3)]
        assert len(set(moved)) == 1, f"clip {k}: frames moved differently {moved}"
        dy, dx = moved[0]
        assert abs(dy) <= 2 and abs(dx) <= 2
        offsets.add(moved[0])
    assert len(offsets) > 10  # offsets differ from clip to clip (25 possible)
    # The motion between frames is what survives.
    for k in range(len(frames)):
        for j in range(2):
            before = torch.tensor(_hot_place(frames[k, j + 1])) - torch.tensor(_hot_place(frames[k, j]))
            after = torch.tensor(_hot_place(out[k, j + 1])) - torch.tensor(_hot_place(out[k, j]))
            assert torch.equal(before, after)


def test_borders_repeat_and_zero_shift_is_the_identity():
    frames = torch.arange(16.0).view(1, 1, 1, 4, 4).expand(1, 2, 3, 4, 4).contiguous()
    assert shift_clips(frames, 0) is frames
    out = shift_clips(frames, 3, torch.Generator().manual_seed(1))
    # Replicate padding: every value comes from the frame, and rows/columns stay monotone.
    assert set(out.unique().tolist()) <= set(frames.unique().tolist())
    assert (out.diff(dim=-1) >= 0).all() and (out.diff(dim=-2) >= 0).all()
    with pytest.raises(ValueError, match="max_shift"):
        shift_clips(frames, -1)
    with pytest.raises(ValueError, match="B, T, C, H, W"):
        shift_clips(frames[0], 1)


def _tiny_claw() -> CLAW:
    lam = LatentActionModel(image_size=12, patch_size=4, dim=16, depth=1, heads=2, latent_dim=8)
    wm = UViT(image_size=12, patch_size=4, dim=16, depth=2, heads=2, latent_dim=8, max_actions=2)
    return CLAW(lam, wm, VPSDE())


def test_training_loss_shifts_the_lams_view_only(monkeypatch):
    torch.manual_seed(0)
    model = _tiny_claw()
    frames, _ = _hot_pixel_clips(b=6, t=3)
    seen: dict[str, list[torch.Tensor]] = {"lam": [], "cond": []}
    lam_forward, wm_forward = model.lam.forward, model.world_model.forward

    def spy_lam(prev, nxt):
        seen["lam"].append(torch.stack([prev, nxt], 1).detach())
        return lam_forward(prev, nxt)

    def spy_wm(x_t, t, z, cond):
        if cond is not None:
            seen["cond"].append(cond.detach())
        return wm_forward(x_t, t, z, cond)

    monkeypatch.setattr(model.lam, "forward", spy_lam)
    monkeypatch.setattr(model.world_model, "forward", spy_wm)
    model.training_loss(frames, 0.5, generator=torch.Generator().manual_seed(0))
    assert torch.equal(seen["lam"][0][:, 0], frames[:, :-1].flatten(0, 1))  # off: the LAM sees the frames
    seen = {"lam": [], "cond": []}
    out = model.training_loss(frames, 0.5, generator=torch.Generator().manual_seed(0), lam_shift=2)
    assert torch.isfinite(out["loss"])
    assert not torch.equal(seen["lam"][0][:, 0], frames[:, :-1].flatten(0, 1))  # on: the LAM's view moved
    assert torch.equal(seen["cond"][0], frames[:, 0])  # ... and the world model's did not


def test_policy_switches_the_shift_on_at_its_start_step(monkeypatch):
    policy_cls = __import__("lerobot_policy_claw.claw.modeling_claw", fromlist=["ClawPolicy"]).ClawPolicy
    policy = policy_cls(tiny_config(lam_shift=2, lam_shift_start_step=3))
    calls: list[dict] = []
    real = policy.model.training_loss

    def spy(*args, **kwargs):
        calls.append(kwargs)
        return real(*args, **kwargs)

    monkeypatch.setattr(policy.model, "training_loss", spy)
    batch = clip_batch(c=policy.config.num_action_tokens)
    for _ in range(5):
        policy.forward(batch)
        policy.update()
    assert [c.get("lam_shift", 0) for c in calls] == [0, 0, 0, 2, 2]
    assert tiny_config().lam_shift == 0  # the paper's behaviour by default
    with pytest.raises(ClawConfigError, match="lam_shift"):
        tiny_config(lam_shift=-1)
    with pytest.raises(ClawConfigError, match="objective=claw only"):
        tiny_config(lam_shift=2, objective="lapo")
    assert CAM in batch
