"""Configuration of `claw_act`: LeRobot's ACT pretrained on CLAW latent actions, then fine-tuned.

The paper's real-world protocol (§4.3.2 and the supplement "Latent Action Policy Training Pipeline"):
pretrain an ACT policy to predict the LAM's 32-d unit-norm latent actions from images, freeze the
vision encoder and fine-tune the rest on robot demos; compare with the same ACT trained from scratch.
One config class covers the three stages through the `stage` field; everything else is ACT's.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import NormalizationMode, PreTrainedConfig
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.act.configuration_act import ACTConfig
from lerobot.utils.constants import OBS_STATE

STAGES = ("pretrain", "finetune", "scratch")
# ResNet stages that can end ACT's backbone (torchvision names), earliest first.
BACKBONE_LAYERS = ("layer1", "layer2", "layer3", "layer4")
# What `pretrain` regresses: CLAW latents (the paper) or the play's true actions (the oracle row).
PRETRAIN_TARGETS = ("latent", "actions")


@PreTrainedConfig.register_subclass("claw_act")
@dataclass
class ClawActConfig(ACTConfig):
    """ACT with a training stage.

    Args:
        stage: `pretrain` (targets are unit-norm latent actions in the dataset's `action` column; the
            action head's output is projected onto the unit sphere; ACTION normalisation is IDENTITY),
            `finetune` (load a `pretrain` checkpoint with `--policy.path`, re-initialise the action head
            and action-input projections for the robot's action size, freeze the ResNet backbone, use
            MEAN_STD action statistics of the robot dataset and its `observation.state`) or `scratch`
            (the same architecture trained on robot actions without pretraining).
        freeze_backbone: Freeze the ResNet backbone (no gradients, not in the optimizer). `None` means the
            stage default: frozen in `finetune`, trained in `pretrain` and `scratch`.
        backbone_layer: The ResNet stage whose output is ACT's image feature map: `layer4` (ACT's choice,
            the default: stride 32, a 2x2 map for a 64x64 image), or `layer3` / `layer2` / `layer1`
            (strides 16 / 8 / 4: 4x4 / 8x8 / 16x16 maps at 64 px). The stages after it are dropped, so an
            earlier cut is also cheaper. It is an architecture field: a fine-tune inherits it from the
            pretrain checkpoint, and the scratch row must be given the same value.
        pretrain_targets: What the `pretrain` stage regresses. `latent` (the default, the paper): unit-norm
            latent actions (claw-relabel output), IDENTITY normalisation, sphere-projected head. `actions`:
            the dataset's true robot actions (play recorded with `claw-sim-record --record_actions=true`),
            MEAN_STD normalisation, plain head, no unit-norm check: the *oracle* pretraining, the ceiling
            that perfect latents would give. Fine-tuning from either is the same.
        use_state: Feed the robot's `observation.state` to ACT (the default, ACT's behaviour). `False` drops
            it from the inputs in every stage (the policy sees only the cameras), e.g. so that a policy
            trained on few demos cannot replay trajectories from proprioception instead of looking.
        optimizer_lr / optimizer_lr_backbone / optimizer_weight_decay: the paper's pretraining recipe
            (Adam, lr 1e-4): ACT's AdamW with weight decay 0 is Adam. Batch size 32 and 100 epochs are
            lerobot-train flags (`--batch_size=32 --steps=...`), see docs/reference/claw_act.md.
        channels_last: Hand the ResNet backbone its images in channels-last memory layout. Only the
            layout changes: the weights, the checkpoint and the outputs are the same to float
            rounding. On a CPU it is faster per train step with the backbone cut after `layer2` (claw-demo's
            cpu preset sets it) and *slower* with ACT's full ResNet-18 (measure it with
            bench/bench_claw_act.py --baseline channels_first), so the default is ACT's own layout.
        backbone_image_size: Resize every camera image to this many pixels square (bilinear, antialiased)
            just before the ResNet backbone, in every stage and at inference, so datasets and the env keep
            their frame size. `None` (the default, ACT's behaviour) feeds the frames at their own size.
            The backbone's cost goes with the pixel count (and the image tokens with it); it is an
            architecture field a fine-tune inherits from its pretrain checkpoint.

    All other fields are ACT's (see `ACTConfig`). `pretrained_backbone_weights` keeps ACT's ImageNet
    default; set it to `null` to work offline.
    """

    stage: str = "pretrain"
    freeze_backbone: bool | None = None
    backbone_layer: str = "layer4"
    use_state: bool = True
    pretrain_targets: str = "latent"
    channels_last: bool = False
    backbone_image_size: int | None = None

    # Paper: Adam, lr 1e-4 (ACT's defaults are 1e-5 with weight decay 1e-4).
    optimizer_lr: float = 1e-4
    optimizer_lr_backbone: float = 1e-4
    optimizer_weight_decay: float = 0.0

    # Without a repo id every lerobot-train run would fail in validation if this were True.
    push_to_hub: bool = False

    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.MEAN_STD,
            "STATE": NormalizationMode.MEAN_STD,
            "ACTION": NormalizationMode.IDENTITY,
        }
    )

    def __post_init__(self):
        super().__post_init__()
        if self.stage not in STAGES:
            raise ValueError(f"--policy.stage must be one of {', '.join(STAGES)}; got {self.stage!r}.")
        if self.pretrain_targets not in PRETRAIN_TARGETS:
            raise ValueError(
                f"--policy.pretrain_targets must be one of {', '.join(PRETRAIN_TARGETS)}; got {self.pretrain_targets!r}."
            )
        if self.backbone_layer not in BACKBONE_LAYERS:
            raise ValueError(
                f"--policy.backbone_layer must be one of {', '.join(BACKBONE_LAYERS)}; got {self.backbone_layer!r}."
            )
        if self.backbone_image_size is not None and self.backbone_image_size < 8:
            raise ValueError(
                f"--policy.backbone_image_size must be at least 8 pixels (or null); got {self.backbone_image_size}."
            )
        # The ACTION mode is owned by the stage. Latent targets must stay on the unit sphere (a
        # MEAN_STD-normalised latent is not unit-norm, so the projected head could not fit it), while
        # real robot actions need their scale removed. A finetune config parsed from a pretrain
        # checkpoint arrives with IDENTITY and is switched here.
        mapping = dict(self.normalization_mapping)
        action_mode = mapping.get("ACTION", NormalizationMode.IDENTITY)
        if self.stage == "pretrain" and self.pretrain_targets == "latent":
            mapping["ACTION"] = NormalizationMode.IDENTITY
        elif action_mode == NormalizationMode.IDENTITY:
            mapping["ACTION"] = NormalizationMode.MEAN_STD
        self.normalization_mapping = mapping

    @property
    def backbone_frozen(self) -> bool:
        """Whether the ResNet backbone is frozen for this stage."""
        return self.stage == "finetune" if self.freeze_backbone is None else self.freeze_backbone

    @property
    def project_to_sphere(self) -> bool:
        """Pretraining predicts latent actions, which live on the unit sphere (not the oracle's actions)."""
        return self.stage == "pretrain" and self.pretrain_targets == "latent"

    def set_dataset_feature_metadata(self, features: dict[str, dict]) -> None:
        """Called by `make_policy` with the training dataset's features before the policy is built.

        With `--policy.path` LeRobot keeps the checkpoint's `input_features`; the pretrain data (play
        video) usually has no robot state, the robot demos do. For `finetune` the state input
        therefore follows the new dataset, so users need no `--policy.input_features=null`. With
        `use_state=False` the state is dropped in every stage.
        """
        if not self.input_features:
            return
        if not self.use_state:
            self.input_features = {k: v for k, v in self.input_features.items() if k != OBS_STATE}
            return
        if self.stage != "finetune":
            return
        state = features.get(OBS_STATE)
        inputs = dict(self.input_features)
        if state is None:
            inputs.pop(OBS_STATE, None)
        else:
            inputs[OBS_STATE] = PolicyFeature(type=FeatureType.STATE, shape=tuple(state["shape"]))
        self.input_features = inputs
