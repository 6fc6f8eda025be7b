"""Configuration of `claw_latent_bc`: the paper's latent behaviour-cloning policy π(z | o) (§4.3.1).

A ResNet-18 reads one camera frame and a linear head replaces its classifier, giving the latent
action the LAM would assign to the expert's next step. It trains with `lerobot-train` on a
`claw-relabel` output (the latent is that dataset's `action`), L1 loss, Adam 1e-4 (the supplement
"Latent Action Policy Training Pipeline"; batch 32 and the epochs are lerobot-train flags). At test
time `claw-lookup-eval` maps its latent to a real action by nearest neighbour in a lookup set.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import NormalizationMode, PreTrainedConfig
from lerobot.optim import AdamConfig


@PreTrainedConfig.register_subclass("claw_latent_bc")
@dataclass
class ClawLatentBCConfig(PreTrainedConfig):
    """π(z | o): ResNet-18 → linear → latent.

    Args:
        image_key: the camera to read (None: the first camera of the dataset).
        image_size: frames are resized (antialiased bilinear) to this square size before the ResNet.
        pretrained_backbone_weights: torchvision weights of the ResNet-18, as LeRobot's ACT
            (`ResNet18_Weights.IMAGENET1K_V1` by default); `null` for a random init (offline machines:
            torchvision would download them).
        unit_norm: whether the prediction is put on the unit sphere. `None` (default) follows the
            relabelled dataset: `latent_unit_norm` in its `meta/claw_relabel.json` (CLAW: true, the
            paper's "normalised to unit norm to match the geometry of the latent space"; LAPO's VQ codes
            and AdaWorld's posterior means: false, a plain linear output). Resolved when the policy is
            built for training and saved in the checkpoint's config.
        optimizer_lr / optimizer_weight_decay: Adam, lr 1e-4, no weight decay (the paper).
    """

    image_key: str | None = None
    image_size: int = 64
    pretrained_backbone_weights: str | None = "ResNet18_Weights.IMAGENET1K_V1"
    unit_norm: bool | None = None
    optimizer_lr: float = 1e-4
    optimizer_weight_decay: float = 0.0
    # Without a repo id every lerobot-train run would fail in validation if this were True.
    push_to_hub: bool = False
    # Images with the dataset's (or ImageNet's, lerobot-train's default) mean / std; the latent as it
    # is: a MEAN_STD latent would leave the unit sphere the LAM's latents live on.
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.MEAN_STD,
            "STATE": NormalizationMode.MEAN_STD,
            "ACTION": NormalizationMode.IDENTITY,
        }
    )

    def __post_init__(self):
        super().__post_init__()
        if self.image_size < 16:
            raise ValueError(f"--policy.image_size={self.image_size}: ResNet-18 needs at least 16 pixels")

    @property
    def observation_delta_indices(self) -> None:
        return None

    @property
    def action_delta_indices(self) -> None:  # one latent per frame: z_t of (o_t, o_{t+s})
        return None

    @property
    def reward_delta_indices(self) -> None:
        return None

    def get_optimizer_preset(self) -> AdamConfig:
        return AdamConfig(lr=self.optimizer_lr, weight_decay=self.optimizer_weight_decay)

    def get_scheduler_preset(self) -> None:
        return None

    def validate_features(self) -> None:
        if not self.image_features:
            raise ValueError("claw_latent_bc needs a camera input (observation.images.*) in the dataset")
        if self.image_key is not None and self.image_key not in self.image_features:
            raise ValueError(f"--policy.image_key={self.image_key!r} is not a camera of the dataset: {sorted(self.image_features)}")
        if self.action_feature is None or len(self.action_feature.shape) != 1:
            raise ValueError("claw_latent_bc trains on a claw-relabel output: its `action` must be the (latent_dim,) latent")

    @property
    def camera_key(self) -> str:
        return self.image_key or next(iter(self.image_features))

    @property
    def latent_dim(self) -> int:
        return int(self.action_feature.shape[0])
