"""Pre/post-processing of `claw_act`: ACT's pipeline, with the stage choosing the ACTION mode.

The steps and their order are ACT's (Rename → AddBatch → Device → Normalize; Unnormalize → Device),
so a claw_act checkpoint's processor files have the same layout as an ACT one. The stage enters only
through `config.normalization_mapping` (see `ClawActConfig.__post_init__`): in `pretrain` the latent
`action` is IDENTITY, so targets and predictions stay on the unit sphere; in `finetune` / `scratch`
robot actions are MEAN_STD with the robot dataset's statistics.
"""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline, make_default_pre_post_processors

from lerobot_policy_claw.claw_act.configuration_claw_act import ClawActConfig


def make_claw_act_pre_post_processors(
    config: ClawActConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    """Builds the (preprocessor, postprocessor) pair for a fresh `claw_act` policy.

    Args:
        config: the policy configuration; its `normalization_mapping` already reflects the stage.
        dataset_stats: statistics of the training dataset (`meta/stats.json`), or None.
    """
    return make_default_pre_post_processors(config, dataset_stats, normalizer_device=config.device)
