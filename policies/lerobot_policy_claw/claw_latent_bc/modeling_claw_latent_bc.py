"""`claw_latent_bc`: π(z | o), a ResNet-18 whose classifier is a linear map to the latent action.

Trained by lerobot-train on a claw-relabel output with the L1 loss of the paper's supplement
("Training Objective"); `select_action` returns the predicted latent, which `claw-lookup-eval`
turns into a real action by nearest neighbour in a lookup set (docs/reference/claw_latent_bc.md).
"""


import json
import logging
from pathlib import Path

import torch
import torch.nn.functional as F
import torchvision
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION
from torch import Tensor, nn

from lerobot_policy_claw.claw_latent_bc.configuration_claw_latent_bc import ClawLatentBCConfig

RELABEL_META = Path("meta/claw_relabel.json")


def relabelled_unit_norm(dataset_meta) -> bool | None:
    """`latent_unit_norm` of a claw-relabel output (None when the dataset has no such record)."""
    root = getattr(dataset_meta, "root", None)
    path = Path(root) / RELABEL_META if root is not None else None
    if path is None or not path.is_file():
        return None
    value = json.loads(path.read_text()).get("latent_unit_norm")
    return None if value is None else bool(value)


class LatentBCNet(nn.Module):
    def __init__(self, latent_dim: int, weights: str | None, image_size: int, unit_norm: bool):
        super().__init__()
        self.backbone = torchvision.models.resnet18(weights=weights)
        self.backbone.fc = nn.Linear(self.backbone.fc.in_features, latent_dim)
        self.image_size, self.unit_norm = image_size, unit_norm

    def forward(self, image: Tensor) -> Tensor:  # (B, 3, H, W) normalised -> (B, latent_dim)
        if image.shape[-2:] != (self.image_size, self.image_size):
            image = F.interpolate(image, size=(self.image_size, self.image_size), mode="bilinear",
                                  align_corners=False, antialias=True)
        z = self.backbone(image)
        return F.normalize(z, dim=-1) if self.unit_norm else z


class ClawLatentBCPolicy(PreTrainedPolicy):
    config_class = ClawLatentBCConfig
    name = "claw_latent_bc"

    def __init__(self, config: ClawLatentBCConfig, dataset_stats=None, dataset_meta=None, **kwargs):
        super().__init__(config)
        config.validate_features()
        if config.unit_norm is None:  # follow the relabelled dataset's latent space; saved with the config
            found = relabelled_unit_norm(dataset_meta)
            if found is None:
                logging.warning("claw_latent_bc: no meta/claw_relabel.json in the dataset; predicting unit-norm latents "
                                "(CLAW's latent space). Set --policy.unit_norm to choose.")
            config.unit_norm = True if found is None else found
        self.model = LatentBCNet(config.latent_dim, config.pretrained_backbone_weights, config.image_size,
                                 bool(config.unit_norm))

    def get_optim_params(self):
        return self.parameters()

    def reset(self) -> None:
        pass

    def _image(self, batch: dict[str, Tensor]) -> Tensor:
        image = batch[self.config.camera_key]
        return image[:, -1] if image.dim() == 5 else image  # (B, n_obs, 3, H, W) -> the current frame

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
        pred = self.model(self._image(batch))
        target = batch[ACTION].reshape(pred.shape).to(pred.dtype)
        loss = F.l1_loss(pred, target)
        with torch.no_grad():
            cosine = F.cosine_similarity(pred, target, dim=-1).mean()
        return loss, {"l1": float(loss.detach()), "cos": float(cosine)}

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        return self.model(self._image(batch))[:, None]

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """(B, latent_dim): the latent action predicted from the current frame."""
        return self.predict_action_chunk(batch)[:, 0]
