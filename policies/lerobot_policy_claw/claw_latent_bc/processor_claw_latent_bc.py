"""Pre/post-processing of `claw_latent_bc`: LeRobot's default pipeline (Rename → AddBatch → Device →
Normalize; Unnormalize → Device). The latent `action` is IDENTITY (configuration_claw_latent_bc)."""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline, make_default_pre_post_processors

from lerobot_policy_claw.claw_latent_bc.configuration_claw_latent_bc import ClawLatentBCConfig


def make_claw_latent_bc_pre_post_processors(
    config: ClawLatentBCConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    return make_default_pre_post_processors(config, dataset_stats, normalizer_device=config.device)
