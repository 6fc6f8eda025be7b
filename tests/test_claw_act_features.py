"""`claw_act --policy.backbone_layer`: a finer image feature map than ACT's layer4 (docs/reference/claw_act.md).

In-process only (no lerobot-train): the default keeps ACT's network tensor for tensor, an earlier cut
gives the finer map, trains, round-trips through save/load, and a fine-tune from a cut pretrain
checkpoint keeps the cut backbone.
"""

from __future__ import annotations

import pytest
import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.act.configuration_act import ACTConfig
from lerobot.policies.act.modeling_act import ACTPolicy
from tiny_policies import TINY_ACT_KW

import lerobot_policy_claw  # noqa: F401  (registers the types, as the CLIs do)
from lerobot_policy_claw.claw_act.configuration_claw_act import ClawActConfig
from lerobot_policy_claw.claw_act.modeling_claw_act import ClawActPolicy

CAMERA = "observation.images.front"


def features(action_dim: int = 4, state: bool = True):
    inputs = {CAMERA: PolicyFeature(type=FeatureType.VISUAL, shape=(3, 64, 64))}
    if state:
        inputs["observation.state"] = PolicyFeature(type=FeatureType.STATE, shape=(7,))
    outputs = {"action": PolicyFeature(type=FeatureType.ACTION, shape=(action_dim,))}
    return inputs, outputs


def make(stage="scratch", action_dim=4, state=True, **kw) -> ClawActPolicy:
    inputs, outputs = features(action_dim, state)
    cfg = ClawActConfig(stage=stage, input_features=inputs, output_features=outputs, device="cpu",
                        **{**TINY_ACT_KW, **kw})
    return ClawActPolicy(cfg)


def batch(b=2, action_dim=4, state=True, chunk=TINY_ACT_KW["chunk_size"]):
    g = torch.Generator().manual_seed(0)
    out = {CAMERA: torch.rand(b, 3, 64, 64, generator=g),
           "action": torch.randn(b, chunk, action_dim, generator=g),
           "action_is_pad": torch.zeros(b, chunk, dtype=torch.bool)}
    if state:
        out["observation.state"] = torch.randn(b, 7, generator=g)
    return out


def test_default_is_acts_layer4_network():
    torch.manual_seed(0)
    ours = make()
    inputs, outputs = features()
    torch.manual_seed(0)
    act = ACTPolicy(ACTConfig(input_features=inputs, output_features=outputs, device="cpu", **TINY_ACT_KW))
    assert ours.config.backbone_layer == "layer4"
    a, b = ours.state_dict(), act.state_dict()
    assert a.keys() == b.keys()
    assert all(torch.equal(a[k], b[k]) for k in a)  # same RNG use: the default changes nothing
    assert ours.model.backbone(batch()[CAMERA])["feature_map"].shape[-2:] == (2, 2)


@pytest.mark.parametrize(("layer", "channels", "side"), [("layer3", 256, 4), ("layer2", 128, 8), ("layer1", 64, 16)])
def test_earlier_cut_gives_finer_map_and_trains(layer, channels, side):
    torch.manual_seed(0)
    policy = make(backbone_layer=layer)
    fmap = policy.model.backbone(batch()[CAMERA])["feature_map"]
    assert fmap.shape[1:] == (channels, side, side)
    assert policy.model.encoder_img_feat_input_proj.in_channels == channels
    later = {"layer1": "layer2", "layer2": "layer3", "layer3": "layer4"}[layer]
    assert not any(k.startswith(f"model.backbone.{later}.") for k in policy.state_dict())
    opt = torch.optim.Adam([p for p in policy.parameters() if p.requires_grad], lr=1e-3)
    data = batch(b=4)
    first = None
    for _ in range(15):
        loss, _ = policy.forward(data)
        first = first if first is not None else loss.item()
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert loss.item() < first
    policy.eval()
    assert policy.predict_action_chunk(data).shape == (4, TINY_ACT_KW["chunk_size"], 4)


def test_bad_layer_is_refused():
    with pytest.raises(ValueError, match="backbone_layer must be one of"):
        make(backbone_layer="layer5")


def test_cut_round_trips_and_finetune_keeps_it(tmp_path):
    torch.manual_seed(0)
    pre = make(stage="pretrain", action_dim=32, state=False, backbone_layer="layer2", backbone_image_size=32)
    pre.save_pretrained(tmp_path / "pre")
    loaded = ClawActPolicy.from_pretrained(tmp_path / "pre")
    assert loaded.config.backbone_layer == "layer2" and loaded.config.backbone_image_size == 32
    assert all(torch.equal(v, pre.state_dict()[k]) for k, v in loaded.state_dict().items())

    inputs, outputs = features()
    from lerobot.configs.policies import PreTrainedConfig

    cfg = PreTrainedConfig.from_pretrained(tmp_path / "pre")
    cfg.stage = "finetune"
    cfg.pretrained_path = tmp_path / "pre"
    cfg.input_features, cfg.output_features = inputs, outputs
    cfg.__post_init__()
    ft = ClawActPolicy.from_pretrained(tmp_path / "pre", config=cfg)
    assert ft.config.backbone_layer == "layer2" and ft.config.backbone_frozen
    assert ft.config.backbone_image_size == 32  # the resize is architecture: inherited, not re-given
    seen = []
    next(iter(ft.model.backbone.children())).register_forward_pre_hook(lambda m, a: seen.append(a[0].shape))
    pre_sd, ft_sd = pre.state_dict(), ft.state_dict()
    backbone = [k for k in ft_sd if k.startswith("model.backbone.")]
    assert backbone and all(torch.equal(ft_sd[k], pre_sd[k]) for k in backbone)
    assert torch.equal(ft_sd["model.encoder_img_feat_input_proj.weight"], pre_sd["model.encoder_img_feat_input_proj.weight"])
    assert not any(p.requires_grad for p in ft.model.backbone.parameters())
    assert ft.predict_action_chunk(batch()).shape[-1] == 4
    assert seen and all(tuple(shape[-2:]) == (32, 32) for shape in seen)


def test_use_state_false_drops_the_state_in_every_stage():
    from lerobot.utils.constants import OBS_STATE

    dataset_features = {OBS_STATE: {"dtype": "float32", "shape": (7,)}}
    for stage in ("scratch", "finetune", "pretrain"):
        inputs, outputs = features()
        cfg = ClawActConfig(stage=stage, use_state=False, input_features=inputs, output_features=outputs,
                            device="cpu", **TINY_ACT_KW)
        cfg.set_dataset_feature_metadata(dataset_features)
        assert OBS_STATE not in cfg.input_features and CAMERA in cfg.input_features
    default = ClawActConfig(stage="scratch", input_features=features()[0], output_features=features()[1],
                            device="cpu", **TINY_ACT_KW)
    default.set_dataset_feature_metadata(dataset_features)
    assert OBS_STATE in default.input_features  # the default keeps ACT's inputs
    policy = ClawActPolicy(cfg)
    assert policy.config.robot_state_feature is None
    assert not any("robot_state" in k for k in policy.state_dict())
    policy.eval()
    assert policy.predict_action_chunk(batch()).shape[-1] == 4  # a batch with state is fine, it is unused


def test_oracle_pretrain_regresses_true_actions_and_finetunes_like_latent(tmp_path):
    import numpy as np
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.configs.types import NormalizationMode

    from lerobot_policy_claw.claw_act.modeling_claw_act import SphereLinear

    stats = {"action": {"mean": np.full(4, 0.5), "std": np.full(4, 2.0)}}  # far from unit norm
    inputs, outputs = features(state=False)
    latent = ClawActConfig(stage="pretrain", input_features=inputs, output_features=outputs, device="cpu", **TINY_ACT_KW)
    assert latent.pretrain_targets == "latent" and latent.project_to_sphere  # the default is the paper's
    assert latent.normalization_mapping["ACTION"] is NormalizationMode.IDENTITY
    cfg = ClawActConfig(stage="pretrain", pretrain_targets="actions", input_features=inputs, output_features=outputs,
                        device="cpu", **TINY_ACT_KW)
    assert cfg.normalization_mapping["ACTION"] is NormalizationMode.MEAN_STD and not cfg.project_to_sphere
    torch.manual_seed(0)
    oracle = ClawActPolicy(cfg, dataset_stats=stats)  # real actions are not refused
    assert not isinstance(oracle.model.action_head, SphereLinear)
    oracle.save_pretrained(tmp_path / "oracle")

    ft_cfg = PreTrainedConfig.from_pretrained(tmp_path / "oracle")
    ft_cfg.stage, ft_cfg.pretrained_path = "finetune", tmp_path / "oracle"
    ft_cfg.input_features, ft_cfg.output_features = features()
    ft_cfg.__post_init__()
    ft = ClawActPolicy.from_pretrained(tmp_path / "oracle", config=ft_cfg)
    assert "model.action_head.weight" in ft.reinitialised_keys  # the head is new, as after latent pretraining
    sd, osd = ft.state_dict(), oracle.state_dict()
    assert all(torch.equal(sd[k], osd[k]) for k in sd if k.startswith("model.backbone."))

    with pytest.raises(ValueError, match="pretrain_targets must be one of"):
        ClawActConfig(stage="pretrain", pretrain_targets="rewards")
