"""Model size presets: the paper's configuration (supplement Table 5) and a small CPU one."""

from __future__ import annotations

from typing import Any

from .claw import CLAW
from .lam import LatentActionModel
from .uvit import UViT
from .vpsde import VPSDE

PRESETS: dict[str, dict[str, int]] = {
    "paper": {
        "image_size": 64, "patch_size": 4, "latent_dim": 32,
        "lam_dim": 512, "lam_depth": 8, "lam_heads": 8,
        "wm_dim": 512, "wm_depth": 12, "wm_heads": 8,
        "max_actions": 4,
    },
    # 32x32 frames, 64 tokens each: ~1/15 of the paper's FLOPs per sample, for CPU runs (what such runs
    # learn in minutes, and what they do not yet: docs/log/2026-12-12-model-learning.md, "Learning at CPU scale").
    "small": {
        "image_size": 32, "patch_size": 4, "latent_dim": 32,
        "lam_dim": 128, "lam_depth": 4, "lam_heads": 4,
        "wm_dim": 160, "wm_depth": 6, "wm_heads": 4,
        "max_actions": 4,
    },
}  # fmt: skip


def build_claw(preset: str | dict[str, Any] = "paper", **overrides: Any) -> CLAW:
    """CLAW from a preset name (or dict with the PRESETS keys), with keyword overrides of those keys."""
    if isinstance(preset, str):
        if preset not in PRESETS:
            raise ValueError(f"unknown preset {preset!r}; choose one of {sorted(PRESETS)}")
        cfg = dict(PRESETS[preset])
    else:
        cfg = dict(preset)
    unknown = set(overrides) - set(PRESETS["paper"])
    if unknown:
        raise ValueError(f"unknown preset keys {sorted(unknown)}; valid keys: {sorted(PRESETS['paper'])}")
    cfg.update(overrides)
    lam = LatentActionModel(
        image_size=cfg["image_size"], patch_size=cfg["patch_size"], dim=cfg["lam_dim"],
        depth=cfg["lam_depth"], heads=cfg["lam_heads"], latent_dim=cfg["latent_dim"],
    )  # fmt: skip
    wm = UViT(
        image_size=cfg["image_size"], patch_size=cfg["patch_size"], dim=cfg["wm_dim"], depth=cfg["wm_depth"],
        heads=cfg["wm_heads"], latent_dim=cfg["latent_dim"], max_actions=cfg["max_actions"],
    )  # fmt: skip
    return CLAW(lam, wm, VPSDE())
