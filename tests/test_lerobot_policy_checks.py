"""The checks LeRobot's own policy tests make of every policy type, applied to each type this plugin
registers: the class/config pairing that `lerobot.policies.factory` resolves from the type name,
a policy built from its default config on a dataset's features, and save/load giving the exact
parameters back."""

import inspect

import pytest
import torch
from lerobot.configs.types import FeatureType
from lerobot.policies.factory import get_policy_class, make_policy_config
from lerobot.utils.feature_utils import dataset_to_policy_features

import lerobot_policy_claw  # noqa: F401  (registers the types)

TYPES = ("claw", "claw_act", "claw_latent_bc")
# A small robot dataset's features: one 84x84 camera, a 6-d state and a 6-d action.
FEATURES = {
    "observation.images.front": {"dtype": "video", "shape": (84, 84, 3), "names": ["height", "width", "channels"]},
    "observation.state": {"dtype": "float32", "shape": (6,), "names": None},
    "action": {"dtype": "float32", "shape": (6,), "names": None},
}
# Offline: ACT's ResNet weights would be a torchvision download; users keep the ImageNet default.
OFFLINE = {"claw_act": {"pretrained_backbone_weights": None}, "claw_latent_bc": {"pretrained_backbone_weights": None}}


def _config(policy_type: str):
    cfg = make_policy_config(policy_type, device="cpu", **OFFLINE.get(policy_type, {}))
    features = dataset_to_policy_features(FEATURES)
    cfg.output_features = {k: f for k, f in features.items() if f.type is FeatureType.ACTION}
    cfg.input_features = {k: f for k, f in features.items() if k not in cfg.output_features}
    return cfg


@pytest.mark.parametrize("policy_type", TYPES)
def test_class_and_config_pair_up(policy_type):
    policy_cls = get_policy_class(policy_type)
    cfg = make_policy_config(policy_type)
    assert policy_cls.name == policy_type
    assert cfg.type == policy_type
    # LeRobot compares the config with the real annotation of `__init__`'s `config`, so the modeling
    # modules must not postpone their annotations into strings.
    annotation = inspect.signature(policy_cls.__init__).parameters["config"].annotation
    assert isinstance(annotation, type) and issubclass(cfg.__class__, annotation)


@pytest.mark.parametrize("policy_type", TYPES)
def test_defaults_build_and_save_load_exactly(policy_type, tmp_path):
    policy_cls = get_policy_class(policy_type)
    cfg = _config(policy_type)
    policy = policy_cls(cfg)
    policy.save_pretrained(tmp_path / policy_type)
    loaded = policy_cls.from_pretrained(tmp_path / policy_type, config=cfg)
    before, after = list(policy.parameters()), list(loaded.parameters())
    assert len(before) == len(after) > 0
    torch.testing.assert_close(before, after, rtol=0, atol=0)
