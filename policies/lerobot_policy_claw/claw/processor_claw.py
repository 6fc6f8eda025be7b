"""Pre/post-processors of the `claw` policy: LeRobot's default steps plus a camera resize step.

Pre-processor order: rename → add batch dim → device → `claw/resize_images` → normalize.
The resize sits after the device step so it runs on the accelerator, and before the normalizer so
that any visual statistics would apply at the model resolution (CLAW maps VISUAL to IDENTITY, so
the images leave the pipeline as float in [0, 1] at `image_size`²). Post-processor: the defaults
(unnormalize → cpu); `claw` predicts no actions, so it only matters for LeRobot's bookkeeping.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import torch
import torch.nn.functional as F  # noqa: N812
from lerobot.configs.types import FeatureType, PipelineFeatureType, PolicyFeature
from lerobot.processor import (
    ObservationProcessorStep,
    PolicyAction,
    PolicyProcessorPipeline,
    ProcessorStepRegistry,
    make_default_policy_processor_steps,
    make_policy_processor_pipelines,
)
from lerobot.utils.constants import OBS_IMAGES

from lerobot_policy_claw.claw.configuration_claw import ClawConfig


def resize_frames(frames: torch.Tensor, size: int) -> torch.Tensor:
    """Resizes a frame `(..., 3, H, W)` or clip `(B, T, 3, H, W)` to `size`² (bilinear, antialiased).

    Integer images are cast to float in [0, 1] first. A tensor already at `size`² is returned as is.
    """
    if frames.dim() < 3:
        raise ValueError(f"expected images shaped (..., 3, H, W), got {tuple(frames.shape)}")
    if not frames.is_floating_point():
        frames = frames.float() / 255.0
    if frames.shape[-2:] == (size, size):
        return frames
    lead = frames.shape[:-3]
    flat = frames.reshape(-1, *frames.shape[-3:])  # (N, 3, H, W)
    # Antialiasing matters when downscaling camera frames (e.g. 224² → 64²): without it fine texture
    # aliases into moiré that the world model would then have to learn to predict.
    out = F.interpolate(flat.float(), size=(size, size), mode="bilinear", align_corners=False, antialias=True)
    return out.clamp_(0.0, 1.0).reshape(*lead, *out.shape[-3:]).to(frames.dtype)


@ProcessorStepRegistry.register(name="claw/resize_images")
@dataclass
class ClawResizeImagesProcessorStep(ObservationProcessorStep):
    """Resizes camera images (single frames or delta-index clips) to the model resolution.

    Attributes:
        image_size: Side of the square output image.
        keys: Camera keys to resize; empty means every key under `observation.images.`.
    """

    image_size: int = 64
    keys: list[str] = field(default_factory=list)

    def _selected(self, key: str) -> bool:
        return key in self.keys if self.keys else key.startswith(f"{OBS_IMAGES}.")

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        for key, value in observation.items():
            if self._selected(key) and isinstance(value, torch.Tensor):
                observation[key] = resize_frames(value, self.image_size)
        return observation

    def get_config(self) -> dict[str, Any]:
        return {"image_size": self.image_size, "keys": list(self.keys)}

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        obs = dict(features.get(PipelineFeatureType.OBSERVATION, {}))
        for key, feature in obs.items():
            if feature.type is FeatureType.VISUAL and self._selected(key):
                obs[key] = PolicyFeature(
                    type=feature.type, shape=(feature.shape[0], self.image_size, self.image_size)
                )
        return {**features, PipelineFeatureType.OBSERVATION: obs}


def make_claw_pre_post_processors(
    config: ClawConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    """Builds the `claw` pre-processor (resize to `config.image_size`) and post-processor.

    Args:
        config: The policy config; `image_size` and the camera list come from it.
        dataset_stats: Dataset statistics for the normalizer (unused for IDENTITY features).
    """
    steps = make_default_policy_processor_steps(config, dataset_stats)
    keys = sorted(config.image_features) if config.input_features else []
    resize = ClawResizeImagesProcessorStep(image_size=config.image_size, keys=keys)
    input_steps = [steps.rename_observations, steps.add_batch_dim, steps.to_device, resize, steps.normalize]
    output_steps = [steps.unnormalize, steps.to_cpu]
    return make_policy_processor_pipelines(input_steps=input_steps, output_steps=output_steps)
