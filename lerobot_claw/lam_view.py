"""What the LAM sees of a training clip: an optional random translation (not in the paper).

`shift_clips` moves every frame of a clip by the same random whole-pixel offset (replicate padding,
then a crop back to the frame size), a new offset per clip. The motion between the clip's frames
survives; where the motion happens does not. Fed only to the LAM while the world model keeps the
unshifted frames, it leaves the LAM nothing reliable to report but the motion itself — the place
of the arm, which otherwise leaks into z as the next absolute position (docs/log/2026-12-16-latent-action-recipe.md, "Latents
that carry the action"). `CLAW.training_loss(..., lam_shift=k)` applies it; the policy switches it
on at `lam_shift_start_step`, once the world model has learned to listen to z at all.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F  # noqa: N812
from torch import Tensor


def shift_clips(frames: Tensor, max_shift: int, generator: torch.Generator | None = None) -> Tensor:
    """(B, T, C, H, W) -> the same shape, clip b translated by (dy_b, dx_b) ∈ [-max_shift, max_shift]².

    A frame content at (y, x) lands at (y + dy, x + dx); pixels shifted in from outside repeat the
    border. `max_shift=0` returns `frames` itself.
    """
    if frames.dim() != 5:
        raise ValueError(f"shift_clips expects (B, T, C, H, W), got shape {tuple(frames.shape)}")
    if max_shift < 0:
        raise ValueError(f"max_shift must be >= 0, got {max_shift}")
    if max_shift == 0:
        return frames
    b, t, c, h, w = frames.shape
    s = max_shift
    padded = F.pad(frames.reshape(b, t * c, h, w), (s, s, s, s), mode="replicate")
    gen_device = generator.device if generator is not None else frames.device
    offsets = torch.randint(0, 2 * s + 1, (b, 2), generator=generator, device=gen_device).to(frames.device)
    # Crop origin (oy, ox) in the padded frame = (s - dy, s - dx); gather rows then columns.
    rows = (offsets[:, 0:1] + torch.arange(h, device=frames.device)).view(b, 1, h, 1).expand(b, t * c, h, w + 2 * s)
    out = padded.gather(2, rows)
    cols = (offsets[:, 1:2] + torch.arange(w, device=frames.device)).view(b, 1, 1, w).expand(b, t * c, h, w)
    return out.gather(3, cols).view(b, t, c, h, w)
