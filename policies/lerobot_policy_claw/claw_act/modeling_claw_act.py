"""`claw_act`: LeRobot's ACT, pretrained on CLAW latent actions and fine-tuned on robot demos.

Paper: CLAW §4.3.2 and the supplement "Latent Action Policy Training Pipeline" (following LAPA).
What differs from `ACTPolicy` (which is reused unchanged, not copied):
- `pretrain`: the action head's output is projected onto the unit sphere, because the targets are the
  LAM's unit-norm latents; ACT's masked L1 (+ its CVAE KL term) is then the paper's L1 objective.
- `finetune`: loading a `pretrain` checkpoint keeps every shape-matching tensor except the action head
  and the action-input projection (their meaning changes from latent to robot action), and the ResNet
  backbone is frozen.
- Image-only datasets work: ACT 0.6.1 reads `observation.state` for its device even without a state
  input, so an empty placeholder is supplied.
- A checkpoint of the wrong kind (plain `act`, `claw`, or a `claw_act` of an unsuitable stage) fails
  with a message naming the path and the command to use instead.
"""


import json
import logging
from collections import OrderedDict
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F  # noqa: N812
from lerobot.configs import PreTrainedConfig
from lerobot.policies.act.modeling_act import ACTPolicy
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE
from lerobot.utils.device_utils import resolve_safetensors_device
from safetensors.torch import load_file
from torch import Tensor, nn
from torchvision.models._utils import IntermediateLayerGetter

from lerobot_policy_claw.claw_act.configuration_claw_act import ClawActConfig

logger = logging.getLogger(__name__)

# Tensors whose meaning is "latent action" in a pretrain checkpoint; fine-tuning always re-initialises them.
ACTION_SPECIFIC_PREFIXES = ("model.action_head.", "model.vae_encoder_action_input_proj.")
# Pretraining a unit-norm target: E||z||^2 = sum_i (mean_i^2 + std_i^2) must be 1.
UNIT_NORM_TOLERANCE = 0.1


class SphereLinear(nn.Linear):
    """A linear layer whose output rows are ℓ2-normalised (same parameter names as `nn.Linear`)."""

    def forward(self, x: Tensor) -> Tensor:
        return F.normalize(super().forward(x), dim=-1)


class CheckpointMismatchError(ValueError):
    """The pretrained path holds a checkpoint `claw_act` cannot start this stage from."""


class ClawActPolicy(ACTPolicy):
    """ACT whose stage (`pretrain` / `finetune` / `scratch`) decides head, freezing and loading."""

    config_class = ClawActConfig
    name = "claw_act"

    def __init__(self, config: ClawActConfig, dataset_stats: dict | None = None, **kwargs):
        if not isinstance(config, ClawActConfig):
            raise CheckpointMismatchError(
                f"ClawActPolicy needs a claw_act config, got a {getattr(config, 'type', type(config).__name__)!r} "
                "one. Load that checkpoint with its own policy class, or pretrain claw_act with "
                "`lerobot-train --policy.type=claw_act` on a claw-relabel dataset."
            )
        if config.stage == "finetune" and not config.pretrained_path:
            raise CheckpointMismatchError(
                "--policy.stage=finetune starts from a pretrain checkpoint, but none was given. Pass "
                "--policy.path=<claw_act pretrain run>/checkpoints/last/pretrained_model (folder or Hub id), "
                "or train the baseline with --policy.type=claw_act --policy.stage=scratch."
            )
        if config.project_to_sphere and dataset_stats is not None:
            _check_unit_norm_targets(dataset_stats)
        # In finetune every backbone weight comes from the checkpoint, so ImageNet weights would be
        # downloaded only to be overwritten (and fail offline).
        backbone_weights = config.pretrained_backbone_weights
        if config.stage == "finetune":
            config.pretrained_backbone_weights = None
        try:
            super().__init__(config, **kwargs)
        finally:
            config.pretrained_backbone_weights = backbone_weights

        if config.backbone_layer != "layer4" and hasattr(self.model, "backbone"):
            _cut_backbone(self.model, config.backbone_layer)
        if config.project_to_sphere:
            head = self.model.action_head
            self.model.action_head = SphereLinear(head.in_features, head.out_features)
            self.model.action_head.load_state_dict(head.state_dict())
        if config.backbone_frozen and hasattr(self.model, "backbone"):
            self.model.backbone.requires_grad_(False)
        if config.backbone_image_size is not None and hasattr(self.model, "backbone"):
            # Registered before the channels-last hook, so the resized image is what gets re-laid out.
            self.model.backbone.register_forward_pre_hook(_resize_hook(config.backbone_image_size))
        if config.channels_last and hasattr(self.model, "backbone"):
            # A hook, not a wrapper module: the state-dict keys (and so every checkpoint) stay ACT's.
            self.model.backbone.register_forward_pre_hook(_to_channels_last)

    @classmethod
    def from_pretrained(
        cls, pretrained_name_or_path: str | Path, *, config: ClawActConfig | None = None, **kwargs
    ):
        """`PreTrainedPolicy.from_pretrained`, refusing non-claw_act checkpoints with a message naming them."""
        if config is None:
            hub_keys = (
                "force_download",
                "resume_download",
                "proxies",
                "token",
                "cache_dir",
                "local_files_only",
                "revision",
            )
            config = PreTrainedConfig.from_pretrained(
                pretrained_name_or_path, **{k: kwargs[k] for k in hub_keys if k in kwargs}
            )
        if not isinstance(config, ClawActConfig):
            raise CheckpointMismatchError(_wrong_type_message(config.type, str(pretrained_name_or_path)))
        return super().from_pretrained(pretrained_name_or_path, config=config, **kwargs)

    def _with_state_placeholder(self, batch: dict[str, Tensor]) -> dict[str, Tensor]:
        """ACT 0.6.1 reads `batch['observation.state'].device` even when the policy has no state input."""
        if self.config.robot_state_feature is not None or OBS_STATE in batch:
            return batch
        if self.config.image_features:
            ref = batch[next(iter(self.config.image_features))]
        else:
            ref = batch[OBS_ENV_STATE]
        batch = dict(batch)  # shallow copy: the caller's dict stays as it was
        batch[OBS_STATE] = ref.new_zeros(ref.shape[0], 0)  # (B, 0)
        return batch

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
        """ACT's loss: masked L1 on (projected) chunks, plus the CVAE KL term when `use_vae`."""
        return super().forward(self._with_state_placeholder(batch))

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """(B, chunk_size, action_dim); unit-norm rows in the pretrain stage."""
        return super().predict_action_chunk(self._with_state_placeholder(batch))

    @classmethod
    def _load_as_safetensor(cls, model: "ClawActPolicy", model_file: str, map_location: str, strict: bool):
        """Loads `model_file` according to the checkpoint's stage and the model's stage.

        Same stage (evaluation, resuming): every tensor, shapes must match. `pretrain` checkpoint into
        a `finetune` model: shape-matching tensors except the action-specific ones; everything not
        loaded keeps its fresh initialisation and is logged. Other combinations are refused.
        """
        ckpt_type, ckpt_stage = _checkpoint_identity(model_file)
        stage = model.config.stage
        where = str(Path(model_file).parent)
        if ckpt_type != "claw_act":
            raise CheckpointMismatchError(_wrong_type_message(ckpt_type, where))
        state = load_file(model_file, device=resolve_safetensors_device(map_location))
        own = model.state_dict()

        if stage == "finetune" and ckpt_stage == "pretrain":
            kept = {
                k: v
                for k, v in state.items()
                if k in own and own[k].shape == v.shape and not k.startswith(ACTION_SPECIFIC_PREFIXES)
            }
            model.load_state_dict(kept, strict=False)
            reinit = sorted(k for k in own if k not in kept)
            dropped = sorted(k for k in state if k not in kept)
            logger.info(
                "claw_act finetune from %s: loaded %d tensors, re-initialised %d: %s; dropped from checkpoint: %s",
                where,
                len(kept),
                len(reinit),
                reinit,
                dropped,
            )
            model.reinitialised_keys = reinit
            return model

        if ckpt_stage != stage:
            raise CheckpointMismatchError(_wrong_stage_message(ckpt_stage, stage, where))
        mismatched = [
            f"{k}: checkpoint {tuple(v.shape)} vs policy {tuple(own[k].shape)}"
            for k, v in state.items()
            if k in own and own[k].shape != v.shape
        ]
        if mismatched:
            hint = (
                " The dataset's action is not the latent the checkpoint was pretrained on: to fine-tune on "
                "robot actions add --policy.stage=finetune."
                if stage == "pretrain"
                else " The dataset's features differ from the ones this checkpoint was trained on; fine-tune "
                "from the pretrain checkpoint instead."
            )
            raise CheckpointMismatchError(
                f"claw_act checkpoint {where} (stage {ckpt_stage}) does not fit the policy: "
                + "; ".join(mismatched)
                + "."
                + hint
            )
        missing, unexpected = model.load_state_dict(state, strict=strict)
        if missing or unexpected:
            logger.warning("claw_act load from %s: missing %s, unexpected %s", where, missing, unexpected)
        model.reinitialised_keys = list(missing)
        return model


def _resize_hook(size: int):
    """A backbone forward pre-hook resizing its image input to `size` x `size` (bilinear, antialiased;
    a no-op on images already that size). Parameters and checkpoint keys are untouched."""

    def hook(module: nn.Module, args: tuple) -> tuple:
        image = args[0]
        if tuple(image.shape[-2:]) == (size, size):
            return None
        resized = F.interpolate(image, size=(size, size), mode="bilinear", antialias=True, align_corners=False)
        return (resized, *args[1:])

    return hook


def _to_channels_last(module: nn.Module, args: tuple) -> tuple:
    """Forward pre-hook: the backbone's image input in channels-last layout (the parameters stay as
    they are, so the safetensors checkpoint is unchanged); oneDNN then runs the convolutions in NHWC."""
    return (args[0].contiguous(memory_format=torch.channels_last), *args[1:])


def _cut_backbone(model: nn.Module, layer: str) -> None:
    """Ends ACT's ResNet at `layer` and re-sizes the 1x1 projection of its feature map.

    The kept stages are the same modules (same parameter names and weights, ImageNet ones included);
    the stages after `layer` are dropped. The projection gets the new channel count and a fresh
    (PyTorch default) initialisation, as ACT gives it.
    """
    kept = {}
    for name, module in model.backbone.named_children():
        kept[name] = module
        if name == layer:
            break
    else:
        raise ValueError(f"backbone has no stage {layer!r}: {list(model.backbone)}")
    model.backbone = IntermediateLayerGetter(nn.Sequential(OrderedDict(kept)), return_layers={layer: "feature_map"})
    stage = kept[layer]
    channels = stage[-1].conv3.out_channels if hasattr(stage[-1], "conv3") else stage[-1].conv2.out_channels
    old = model.encoder_img_feat_input_proj
    model.encoder_img_feat_input_proj = nn.Conv2d(channels, old.out_channels, kernel_size=1)


def _checkpoint_identity(model_file: str) -> tuple[str | None, str | None]:
    """(policy type, claw_act stage) from the `config.json` next to `model_file`."""
    config_file = Path(model_file).parent / "config.json"
    if not config_file.is_file():
        raise CheckpointMismatchError(
            f"No config.json next to {model_file}: a claw_act checkpoint is a LeRobot pretrained_model folder "
            "(config.json + model.safetensors), e.g. <run>/checkpoints/last/pretrained_model."
        )
    config = json.loads(config_file.read_text())
    return config.get("type"), config.get("stage")


def _wrong_type_message(ckpt_type: str | None, where: str) -> str:
    if ckpt_type == "claw":
        return (
            f"{where} is a CLAW latent action / world model checkpoint (type 'claw'), not a claw_act policy. "
            f"Use it to label videos: `claw-relabel --policy.path={where} --dataset.root=<videos> "
            "--output_root=<out> ...`, then pretrain `lerobot-train --policy.type=claw_act "
            "--dataset.root=<out>`, and fine-tune from that run's checkpoint."
        )
    if ckpt_type == "act":
        return (
            f"{where} is a plain LeRobot 'act' checkpoint, not a claw_act one. Fine-tune it as ACT with "
            f"`lerobot-train --policy.path={where}` (no --policy.stage), or pretrain claw_act first with "
            "`lerobot-train --policy.type=claw_act` on a claw-relabel dataset."
        )
    return (
        f"{where} holds a {ckpt_type!r} checkpoint; claw_act loads only claw_act checkpoints "
        "(made by `lerobot-train --policy.type=claw_act`)."
    )


def _wrong_stage_message(ckpt_stage: str | None, stage: str, where: str) -> str:
    if stage == "finetune":
        return (
            f"--policy.stage=finetune starts from a claw_act *pretrain* checkpoint, but {where} is a "
            f"{ckpt_stage!r} checkpoint. Pass the pretrain run's checkpoints/last/pretrained_model; to continue "
            f"this run use `lerobot-train --config_path={where}/train_config.json --resume=true`, to evaluate "
            f"it `lerobot-eval --policy.path={where}`."
        )
    if stage == "scratch":
        return (
            f"--policy.stage=scratch trains from a fresh initialisation, but a checkpoint ({where}, stage "
            f"{ckpt_stage!r}) was given. Use `--policy.type=claw_act --policy.stage=scratch` without "
            "--policy.path, or --policy.stage=finetune to start from a pretrain checkpoint."
        )
    return (
        f"{where} is a {ckpt_stage!r} claw_act checkpoint; --policy.stage=pretrain predicts latent actions "
        "and only continues a pretrain checkpoint. Fine-tuned and scratch policies predict robot actions: "
        "keep their own stage (it is in their config.json)."
    )


def _check_unit_norm_targets(dataset_stats: dict) -> None:
    """Refuses to pretrain on an `action` column that cannot be unit-norm latents."""
    stats = dataset_stats.get(ACTION)
    if not stats or "mean" not in stats or "std" not in stats:
        return
    mean = np.asarray(stats["mean"], dtype=np.float64)
    std = np.asarray(stats["std"], dtype=np.float64)
    mean_sq_norm = float(np.sum(mean**2 + std**2))  # = E||a||^2
    if abs(mean_sq_norm - 1.0) > UNIT_NORM_TOLERANCE:
        raise CheckpointMismatchError(
            f"--policy.stage=pretrain trains on unit-norm latent actions (claw-relabel output), but this "
            f"dataset's `action` has E||a||^2 = {mean_sq_norm:.3f} (dim {mean.shape[-1]}). Relabel it first with "
            "`claw-relabel`, or train on robot actions with --policy.stage=scratch (or finetune from a pretrain "
            "checkpoint)."
        )
