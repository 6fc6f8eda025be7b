"""`claw_act`: registration, pretraining on latents, fine-tuning with a frozen encoder, scratch, loading.

The end-to-end parts run the real `lerobot-train` on tiny generated datasets with tiny ACT dims; one
pretrain, one finetune and one scratch run are shared by the tests of this module.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import run_cli
from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, NormalizationMode, PolicyFeature
from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.policies.act.configuration_act import ACTConfig
from lerobot.policies.act.modeling_act import ACTPolicy
from lerobot.policies.factory import get_policy_class, make_policy, make_pre_post_processors
from safetensors.torch import load_file
from tiny_policies import TINY_ACT_FLAGS, TINY_ACT_KW

import lerobot_policy_claw  # noqa: F401  (registers the types, as the CLIs do)
from lerobot_policy_claw.claw_act.configuration_claw_act import ClawActConfig
from lerobot_policy_claw.claw_act.modeling_claw_act import CheckpointMismatchError, ClawActPolicy

CAMERA = "observation.images.front"
TINY_ACT = TINY_ACT_FLAGS
TINY_KW = {**TINY_ACT_KW, "device": "cpu"}
RUN = ["--policy.device=cpu", "--wandb.enable=false", "--num_workers=0", "--dataset.video_backend=pyav"]
LOG_LINE = re.compile(r"step:(\d+) .*?\bloss:([0-9.]+).*?l1_loss:([0-9.]+)")


def train(dataset: tuple[str, Path], output_dir: Path, *args: str, steps: int, check: bool = True):
    repo_id, root = dataset
    return run_cli(
        [
            "lerobot-train",
            f"--dataset.repo_id={repo_id}",
            f"--dataset.root={root}",
            *RUN,
            f"--steps={steps}",
            "--batch_size=8",
            "--log_freq=2",
            f"--save_freq={steps}",
            f"--output_dir={output_dir}",
            *args,
        ],
        timeout=600,
        check=check,
    )


def logged_losses(proc) -> list[tuple[int, float, float]]:
    """(step, loss, l1_loss) of every log line of a lerobot-train run."""
    text = proc.stdout + proc.stderr
    return [(int(s), float(loss), float(l1)) for s, loss, l1 in LOG_LINE.findall(text)]


def checkpoint(output_dir: Path) -> Path:
    return output_dir / "checkpoints" / "last" / "pretrained_model"


def make_latent_dataset(root: Path, repo_id: str = "local/latent_world", episodes: int = 4, length: int = 24):
    """Action-free block world whose `action` is a unit-norm 32-d latent of the true motion.

    A stand-in for a claw-relabel output that does not depend on a trained LAM: z_t is a fixed random
    projection of (velocity, 1), normalised, so it lives on the sphere and varies with the motion.
    """
    from claw_dataset_tools.synthetic import render_block_world

    rng = np.random.default_rng(3)
    projection = rng.normal(size=(3, 32))
    features = {
        CAMERA: {"dtype": "video", "shape": (64, 64, 3), "names": ["height", "width", "channels"]},
        "action": {"dtype": "float32", "shape": (32,), "names": [f"z{i}" for i in range(32)]},
    }
    dataset = LeRobotDataset.create(repo_id=repo_id, fps=10, features=features, root=root, use_videos=True)
    for _ in range(episodes):
        episode = render_block_world(rng, length, 64)
        z = np.concatenate([episode.actions, np.ones((length, 1))], axis=1) @ projection
        z = (z / np.linalg.norm(z, axis=1, keepdims=True)).astype(np.float32)
        for t in range(length):
            dataset.add_frame({CAMERA: episode.frames[t], "action": z[t], "task": "play"})
        dataset.save_episode()
    dataset.finalize()
    return repo_id, root


def observation(dataset: tuple[str, Path], index: int) -> dict:
    """One dataset frame as an environment-like observation dict (unbatched, float images in [0, 1])."""
    repo_id, root = dataset
    item = LeRobotDataset(repo_id, root=root, video_backend="pyav")[index]
    obs = {k: v for k, v in item.items() if k.startswith("observation.")}
    obs["task"] = item["task"]
    return obs


def load_with_processors(path: Path | str):
    cfg = PreTrainedConfig.from_pretrained(path)
    policy = get_policy_class(cfg.type).from_pretrained(path)
    pre, post = make_pre_post_processors(
        policy.config,
        pretrained_path=str(path),
        preprocessor_overrides={"device_processor": {"device": "cpu"}},
    )
    return policy, pre, post


@pytest.fixture(scope="module")
def latent_dataset(tmp_path_factory):
    return make_latent_dataset(tmp_path_factory.mktemp("claw_act") / "latent_world")


@pytest.fixture(scope="module")
def pretrain_run(latent_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("claw_act") / "pretrain"
    proc = train(latent_dataset, out, "--policy.type=claw_act", *TINY_ACT, steps=20)
    return checkpoint(out), proc


@pytest.fixture(scope="module")
def finetune_run(pretrain_run, block_world_with_actions, tmp_path_factory):
    out = tmp_path_factory.mktemp("claw_act") / "finetune"
    proc = train(
        block_world_with_actions,
        out,
        f"--policy.path={pretrain_run[0]}",
        "--policy.stage=finetune",
        "--policy.optimizer_lr=1e-3",
        steps=20,
    )
    return checkpoint(out), proc


@pytest.fixture(scope="module")
def scratch_run(block_world_with_actions, tmp_path_factory):
    out = tmp_path_factory.mktemp("claw_act") / "scratch"
    proc = train(
        block_world_with_actions, out, "--policy.type=claw_act", "--policy.stage=scratch", *TINY_ACT, steps=2
    )
    return checkpoint(out), proc


def test_registration_and_stage_defaults():
    assert get_policy_class("claw_act") is ClawActPolicy
    assert ClawActPolicy.name == "claw_act" and ClawActPolicy.config_class is ClawActConfig
    assert PreTrainedConfig.get_choice_class("claw_act") is ClawActConfig
    from lerobot_policy_claw.claw_act.processor_claw_act import make_claw_act_pre_post_processors  # noqa: F401

    cfg = ClawActConfig()
    assert cfg.pretrained_backbone_weights == "ResNet18_Weights.IMAGENET1K_V1"  # users keep ImageNet
    assert cfg.push_to_hub is False and cfg.optimizer_lr == 1e-4 and cfg.optimizer_weight_decay == 0.0
    assert cfg.normalization_mapping["ACTION"] is NormalizationMode.IDENTITY and not cfg.backbone_frozen
    finetune = ClawActConfig(stage="finetune")
    assert finetune.normalization_mapping["ACTION"] is NormalizationMode.MEAN_STD and finetune.backbone_frozen
    scratch = ClawActConfig(stage="scratch")
    assert (
        scratch.normalization_mapping["ACTION"] is NormalizationMode.MEAN_STD and not scratch.backbone_frozen
    )
    assert ClawActConfig(stage="scratch", freeze_backbone=True).backbone_frozen
    with pytest.raises(ValueError, match="--policy.stage must be one of pretrain, finetune, scratch"):
        ClawActConfig(stage="pretraining")


def tiny_config(stage: str, action_dim: int, with_state: bool, **kw) -> ClawActConfig:
    inputs = {CAMERA: PolicyFeature(FeatureType.VISUAL, (3, 64, 64))}
    if with_state:
        inputs["observation.state"] = PolicyFeature(FeatureType.STATE, (2,))
    return ClawActConfig(
        stage=stage,
        input_features=inputs,
        output_features={"action": PolicyFeature(FeatureType.ACTION, (action_dim,))},
        **TINY_KW,
        **kw,
    )


def test_image_only_batch_works_where_act_fails():
    torch.manual_seed(0)
    batch = {
        CAMERA: torch.rand(2, 3, 64, 64),
        "action": torch.nn.functional.normalize(torch.randn(2, 4, 32), dim=-1),
        "action_is_pad": torch.zeros(2, 4, dtype=torch.bool),
    }
    act_cfg = ACTConfig(
        input_features=tiny_config("pretrain", 32, False).input_features,
        output_features=tiny_config("pretrain", 32, False).output_features,
        **TINY_KW,
    )
    with pytest.raises(KeyError, match="observation.state"):
        ACTPolicy(act_cfg).forward(batch)  # LeRobot 0.6.1's limitation that claw_act handles
    policy = ClawActPolicy(tiny_config("pretrain", 32, False))
    loss, logs = policy.forward(batch)
    loss.backward()
    assert torch.isfinite(loss) and "l1_loss" in logs
    chunk = policy.predict_action_chunk({CAMERA: batch[CAMERA]})
    assert chunk.shape == (2, 4, 32)
    torch.testing.assert_close(chunk.norm(dim=-1), torch.ones(2, 4))
    assert "observation.state" not in batch  # the caller's batch is not modified


def test_channels_last_changes_the_layout_only():
    """channels_last=true hands the backbone channels-last images; weights, state-dict keys, loss and
    gradients are those of ACT's own layout (the default) to float rounding."""
    torch.manual_seed(0)
    batch = {
        CAMERA: torch.rand(2, 3, 64, 64),
        "observation.state": torch.randn(2, 2),
        "action": torch.randn(2, 4, 2),
        "action_is_pad": torch.zeros(2, 4, dtype=torch.bool),
    }
    nchw = ClawActPolicy(tiny_config("scratch", 2, True))
    nhwc = ClawActPolicy(tiny_config("scratch", 2, True, channels_last=True))
    assert not nchw.config.channels_last  # the default: ACT's layout
    nhwc.load_state_dict(nchw.state_dict())
    assert list(nhwc.state_dict()) == list(nchw.state_dict())
    seen = {}
    for name, policy in (("nchw", nchw), ("nhwc", nhwc)):
        body = next(iter(policy.model.backbone.children()))  # the stem conv, after the pre-hook
        body.register_forward_pre_hook(lambda m, a, name=name: seen.__setitem__(name, a[0]))
    losses, grads = [], []
    for policy in (nchw, nhwc):
        policy.eval()  # no dropout: the two forwards must agree
        loss, _ = policy.forward(batch)
        loss.backward()
        losses.append(loss.detach())
        grads.append(policy.model.backbone.conv1.weight.grad)
    assert seen["nhwc"].is_contiguous(memory_format=torch.channels_last)
    assert not seen["nchw"].is_contiguous(memory_format=torch.channels_last)
    assert batch[CAMERA].is_contiguous()  # the caller's tensor is left as it was
    torch.testing.assert_close(losses[1], losses[0], rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(grads[1], grads[0], rtol=1e-4, atol=1e-6)
    assert all(t.is_contiguous() for t in nhwc.state_dict().values())  # safetensors saves it as is


def test_backbone_image_size_resizes_before_the_backbone_only():
    """backbone_image_size=N is the default policy fed frames resized to N (same weights and keys, same
    loss and gradients), with the backbone seeing N x N and combined with channels_last; the default
    (None) leaves the frames alone, and a size below 8 is refused."""
    torch.manual_seed(0)
    frames = torch.rand(2, 3, 64, 64)
    batch = {"observation.state": torch.randn(2, 2), "action": torch.randn(2, 4, 2),
             "action_is_pad": torch.zeros(2, 4, dtype=torch.bool)}
    plain = ClawActPolicy(tiny_config("scratch", 2, True))
    assert plain.config.backbone_image_size is None
    resized = ClawActPolicy(tiny_config("scratch", 2, True, backbone_image_size=32, channels_last=True))
    resized.load_state_dict(plain.state_dict())
    assert list(resized.state_dict()) == list(plain.state_dict())
    seen = {}
    for name, policy in (("plain", plain), ("resized", resized)):
        stem = next(iter(policy.model.backbone.children()))
        stem.register_forward_pre_hook(lambda m, a, name=name: seen.__setitem__(name, a[0]))
    small = torch.nn.functional.interpolate(frames, size=(32, 32), mode="bilinear", antialias=True)
    losses, grads = [], []
    for policy, image in ((plain, small), (resized, frames)):
        policy.eval()
        loss, _ = policy.forward({**batch, CAMERA: image})
        loss.backward()
        losses.append(loss.detach())
        grads.append(policy.model.backbone.conv1.weight.grad)
    assert tuple(seen["resized"].shape) == (2, 3, 32, 32)
    assert seen["resized"].is_contiguous(memory_format=torch.channels_last)
    torch.testing.assert_close(losses[1], losses[0], rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(grads[1], grads[0], rtol=1e-4, atol=1e-6)
    # At 64 px the two policies see different images, so their losses differ.
    assert not torch.allclose(plain.forward({**batch, CAMERA: frames})[0], losses[1])
    with pytest.raises(ValueError, match="backbone_image_size"):
        tiny_config("scratch", 2, True, backbone_image_size=4)


def test_pretrain_lowers_l1_and_predicts_unit_norm(pretrain_run, latent_dataset):
    ckpt, proc = pretrain_run
    losses = logged_losses(proc)
    assert len(losses) >= 5, proc.stderr[-2000:]
    first, last = np.mean([l1 for *_, l1 in losses[:2]]), np.mean([l1 for *_, l1 in losses[-2:]])
    assert last < 0.9 * first, losses

    config = json.loads((ckpt / "config.json").read_text())
    assert config["type"] == "claw_act" and config["stage"] == "pretrain"
    assert config["normalization_mapping"]["ACTION"] == "IDENTITY"
    policy, pre, post = load_with_processors(ckpt)
    assert "observation.state" not in policy.config.input_features  # image-only data
    for index in (0, 30, 95):
        chunk = policy.predict_action_chunk(pre(observation(latent_dataset, index)))
        assert chunk.shape == (1, 4, 32)
        torch.testing.assert_close(chunk.norm(dim=-1), torch.ones(1, 4))
        torch.testing.assert_close(post(chunk).norm(dim=-1), torch.ones(1, 4))  # IDENTITY keeps the sphere


def test_pretrain_refuses_real_actions(block_world_with_actions):
    repo_id, root = block_world_with_actions
    stats = LeRobotDatasetMetadata(repo_id, root=root).stats
    with pytest.raises(CheckpointMismatchError, match="unit-norm latent actions"):
        ClawActPolicy(tiny_config("pretrain", 2, True), dataset_stats=stats)


def test_finetune_swaps_heads_freezes_encoder_and_switches_normalisation(pretrain_run, finetune_run):
    pre_ckpt, _ = pretrain_run
    ft_ckpt, proc = finetune_run
    before, after = load_file(pre_ckpt / "model.safetensors"), load_file(ft_ckpt / "model.safetensors")

    # Heads for the robot's 2-d action, state input from the robot dataset (no flag needed).
    assert before["model.action_head.weight"].shape == (32, 32) and after[
        "model.action_head.weight"
    ].shape == (2, 32)
    assert after["model.vae_encoder_action_input_proj.weight"].shape == (32, 2)
    assert after["model.encoder_robot_state_input_proj.weight"].shape == (32, 2)
    assert "model.encoder_robot_state_input_proj.weight" not in before
    assert "re-initialised" in proc.stderr + proc.stdout

    # The ResNet backbone is bit-identical; the rest trained.
    backbone = [k for k in before if k.startswith("model.backbone.")]
    assert len(backbone) > 50
    for key in backbone:
        assert torch.equal(before[key], after[key]), key
    assert not torch.equal(
        before["model.encoder.layers.0.linear1.weight"], after["model.encoder.layers.0.linear1.weight"]
    )

    config = json.loads((ft_ckpt / "config.json").read_text())
    assert config["stage"] == "finetune" and config["normalization_mapping"]["ACTION"] == "MEAN_STD"
    assert config["output_features"]["action"]["shape"] == [2]
    assert config["input_features"]["observation.state"]["shape"] == [2]
    post_stats = load_file(ft_ckpt / "policy_postprocessor_step_0_unnormalizer_processor.safetensors")
    assert post_stats["action.mean"].shape == (2,)
    post_cfg = json.loads((ft_ckpt / "policy_postprocessor.json").read_text())
    assert post_cfg["steps"][0]["config"]["norm_map"]["ACTION"] == "MEAN_STD"

    losses = logged_losses(proc)
    assert np.mean([loss for _, loss, _ in losses[-2:]]) < 0.8 * np.mean(
        [loss for _, loss, _ in losses[:2]]
    ), losses


def test_finetune_backbone_gets_no_gradients_and_is_not_optimised(pretrain_run, block_world_with_actions):
    repo_id, root = block_world_with_actions
    meta = LeRobotDatasetMetadata(repo_id, root=root)
    cfg = PreTrainedConfig.from_pretrained(pretrain_run[0], cli_overrides=["--stage=finetune"])
    cfg.pretrained_path = pretrain_run[0]
    policy = make_policy(cfg, ds_meta=meta)
    policy.train()
    backbone = dict(policy.model.backbone.named_parameters())
    assert backbone and not any(p.requires_grad for p in backbone.values())
    optimised = {id(p) for group in policy.get_optim_params() for p in group["params"]}
    assert not optimised & {id(p) for p in backbone.values()}
    assert id(policy.model.action_head.weight) in optimised

    batch = {
        CAMERA: torch.rand(2, 3, 64, 64),
        "observation.state": torch.rand(2, 2),
        "action": torch.randn(2, 4, 2),
        "action_is_pad": torch.zeros(2, 4, dtype=torch.bool),
    }
    loss, _ = policy.forward(batch)
    loss.backward()
    assert all(p.grad is None for p in backbone.values())
    assert policy.model.action_head.weight.grad is not None


def test_finetuned_policy_selects_actions(finetune_run, block_world_with_actions):
    policy, pre, post = load_with_processors(finetune_run[0])
    policy.reset()
    raw = [policy.select_action(pre(observation(block_world_with_actions, i))).clone() for i in range(5)]
    actions = [post(r.clone()) for r in raw]
    assert all(a.shape == (1, 2) and torch.isfinite(a).all() for a in actions)
    # Outputs are on the scale of the robot actions, not the unit sphere: the head is a plain
    # linear layer (its normalised outputs are not unit-norm), and the postprocessor maps them
    # through the robot dataset's MEAN_STD statistics, action = output * std + mean.
    assert type(policy.model.action_head) is torch.nn.Linear
    norms = torch.cat(raw).norm(dim=-1)
    assert (norms - 1).abs().max() > 1e-3, norms
    stats = LeRobotDatasetMetadata(*block_world_with_actions).stats["action"]
    mean, std = (torch.as_tensor(np.asarray(stats[k]), dtype=torch.float32) for k in ("mean", "std"))
    for r, a in zip(raw, actions, strict=True):
        torch.testing.assert_close(a, r * std + mean)
    assert not torch.allclose(torch.cat(actions), torch.cat(raw), atol=1e-3)  # the statistics are not 0 / 1


def test_round_trip_folder_and_offline_hub_cache(
    finetune_run, pretrain_run, block_world_with_actions, tmp_path
):
    ckpt = finetune_run[0]
    saved = load_file(ckpt / "model.safetensors")
    policy = ClawActPolicy.from_pretrained(ckpt)
    for key, value in policy.state_dict().items():
        assert torch.equal(value, saved[key]), key
    again = tmp_path / "resaved"
    policy.save_pretrained(again)
    reloaded = ClawActPolicy.from_pretrained(again)
    assert (
        reloaded.config.stage == "finetune" and reloaded.config.input_features == policy.config.input_features
    )
    for key, value in reloaded.state_dict().items():
        assert torch.equal(value, saved[key]), key

    # Offline Hub cache: models--org--name/snapshots/<rev>/ + refs/main under a fresh HF_HOME.
    # The pretrain checkpoint goes there too: fine-tuning from a Hub id takes the same loader path.
    home = tmp_path / "hf_home"
    for name, folder in (("claw_act_tiny", ckpt), ("claw_act_pretrain", pretrain_run[0])):
        repo = home / "hub" / f"models--claw-test--{name}"
        shutil.copytree(folder, repo / "snapshots" / "0123456789abcdef")
        (repo / "refs").mkdir()
        (repo / "refs" / "main").write_text("0123456789abcdef")
    script = (
        "import sys, torch, lerobot_policy_claw\n"
        "from safetensors.torch import load_file\n"
        "from lerobot.policies.factory import get_policy_class, make_pre_post_processors\n"
        "p = get_policy_class('claw_act').from_pretrained('claw-test/claw_act_tiny')\n"
        "pre, post = make_pre_post_processors(p.config, pretrained_path='claw-test/claw_act_tiny')\n"
        "saved = load_file(sys.argv[1])\n"
        "assert all(torch.equal(v, saved[k]) for k, v in p.state_dict().items())\n"
        "print('OK', p.config.stage, p.config.output_features['action'].shape)\n"
        "from lerobot.configs.policies import PreTrainedConfig\n"
        "from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata\n"
        "from lerobot.policies.factory import make_policy\n"
        "cfg = PreTrainedConfig.from_pretrained('claw-test/claw_act_pretrain', cli_overrides=['--stage=finetune'])\n"
        "cfg.pretrained_path = 'claw-test/claw_act_pretrain'\n"
        "ft = make_policy(cfg, ds_meta=LeRobotDatasetMetadata(sys.argv[2], root=sys.argv[3]))\n"
        "assert ft.model.action_head.weight.shape == (2, 32)\n"
        "assert not any(p.requires_grad for p in ft.model.backbone.parameters())\n"
        "print('FINETUNE FROM HUB OK')\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("HF_HUB_CACHE", "HUGGINGFACE_HUB_CACHE")}
    env.update(HF_HOME=str(home), HF_HUB_OFFLINE="1")
    proc = subprocess.run(
        [sys.executable, "-c", script, str(ckpt / "model.safetensors"), *map(str, block_world_with_actions)],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "OK finetune (2,)" in proc.stdout and "FINETUNE FROM HUB OK" in proc.stdout


def save_plain_act(path: Path) -> Path:
    cfg = ACTConfig(
        input_features=tiny_config("scratch", 2, False).input_features,
        output_features={"action": PolicyFeature(FeatureType.ACTION, (2,))},
        **TINY_KW,
    )
    ACTPolicy(cfg).save_pretrained(path)
    return path


def save_claw_like(path: Path) -> Path:
    """A `claw`-typed checkpoint folder (config.json of the real ClawConfig, arbitrary weights)."""
    from safetensors.torch import save_file

    from lerobot_policy_claw.claw.configuration_claw import ClawConfig

    path.mkdir(parents=True)
    ClawConfig(device="cpu")._save_pretrained(path)
    save_file({"lam.head.weight": torch.zeros(32, 8)}, str(path / "model.safetensors"))
    return path


def test_mismatched_checkpoints_fail_clearly(tmp_path, pretrain_run, scratch_run, block_world_with_actions):
    act_dir = save_plain_act(tmp_path / "plain_act")
    with pytest.raises(CheckpointMismatchError, match=f"{act_dir}.*plain LeRobot 'act' checkpoint"):
        ClawActPolicy.from_pretrained(act_dir)
    claw_dir = save_claw_like(tmp_path / "claw")
    with pytest.raises(CheckpointMismatchError, match=f"{claw_dir}.*type 'claw'.*claw-relabel"):
        ClawActPolicy.from_pretrained(claw_dir)

    # Through lerobot-train: a plain ACT checkpoint as the pretrain source of a finetune.
    proc = train(
        block_world_with_actions,
        tmp_path / "bad_ft",
        "--policy.type=claw_act",
        "--policy.stage=finetune",
        f"--policy.pretrained_path={act_dir}",
        *TINY_ACT,
        steps=2,
        check=False,
    )
    assert (
        proc.returncode != 0
        and "plain LeRobot 'act' checkpoint" in proc.stderr
        and str(act_dir) in proc.stderr
    )

    # A claw_act checkpoint of the wrong stage: fine-tuning from the scratch baseline.
    scratch_cfg = tiny_config("finetune", 2, True, pretrained_path=scratch_run[0])
    with pytest.raises(
        CheckpointMismatchError, match="starts from a claw_act \\*pretrain\\* checkpoint.*'scratch'"
    ):
        ClawActPolicy.from_pretrained(scratch_run[0], config=scratch_cfg)
    # A pretrain checkpoint on robot actions without --policy.stage=finetune.
    with pytest.raises(CheckpointMismatchError, match="add --policy.stage=finetune"):
        ClawActPolicy.from_pretrained(pretrain_run[0], config=tiny_config("pretrain", 2, False))
    # finetune without any checkpoint.
    with pytest.raises(CheckpointMismatchError, match="--policy.path=<claw_act pretrain run>"):
        ClawActPolicy(tiny_config("finetune", 2, True))


def test_lerobot_train_policy_path_of_another_type_with_stage_gets_the_claw_act_message(tmp_path):
    """`--policy.path=<act | claw checkpoint> --policy.stage=finetune` through the real lerobot-train.

    LeRobot parses `--stage` against the checkpoint's own config class (no such field) and would stop
    with argparse's "unrecognized arguments"; the plugin's start-up check answers first, before any
    dataset is read (the dataset given here does not exist).
    """
    demos = ["--dataset.repo_id=local/robot_demos", f"--dataset.root={tmp_path / 'no_such_dataset'}"]
    plain_act, claw = save_plain_act(tmp_path / "plain_act"), save_claw_like(tmp_path / "claw")
    for ckpt, found in (
        (plain_act, "a plain LeRobot 'act' checkpoint, not a claw_act one"),
        (claw, "a CLAW latent action / world model checkpoint (type 'claw'), not a claw_act policy"),
    ):
        out = tmp_path / f"out_{ckpt.name}"
        rest = [*demos, *RUN, "--steps=2", f"--output_dir={out}"]
        argv = ["lerobot-train", f"--policy.path={ckpt}", "--policy.stage=finetune", *rest]
        proc = run_cli(argv, check=False, timeout=300)
        err = proc.stderr
        assert proc.returncode == 2 and "unrecognized arguments" not in err, err[-3000:]
        # What was found, what is needed, and the command that works (the user's other flags kept).
        assert f"lerobot-train: error: --policy.path={ckpt} is {found}; " in err, err
        assert "its config.json has no --policy.stage." in err
        assert "--policy.stage=finetune needs a claw_act *pretrain* checkpoint" in err
        pretrain_ckpt = "<claw_act pretrain run>/checkpoints/last/pretrained_model"
        finetune = shlex.join([argv[0], f"--policy.path={pretrain_ckpt}", "--policy.stage=finetune", *rest])
        assert finetune in err, err
        if ckpt == plain_act:  # as ACT: the same command without the claw_act flag
            as_act = shlex.join([*argv[:2], *rest, "--policy.push_to_hub=false"])
            assert f"without --policy.stage: {as_act}\n" in err, err
        else:
            assert f"1. claw-relabel --policy.path={ckpt} --dataset.repo_id=<play>" in err, err
        assert not out.exists()  # stopped before training set anything up


def test_start_up_check_leaves_other_command_lines_to_lerobot(tmp_path, capsys):
    """The check fires only for a lerobot CLI, a non-claw_act checkpoint and a claw_act-only flag."""
    from lerobot_policy_claw.claw_act.cli_checks import check_policy_path_overrides

    act_dir = save_plain_act(tmp_path / "plain_act")
    claw_act_dir = tmp_path / "claw_act"
    claw_act_dir.mkdir()
    ClawActConfig(device="cpu")._save_pretrained(claw_act_dir)
    stage = "--policy.stage=finetune"
    for argv in (
        ["lerobot-train", f"--policy.path={claw_act_dir}", stage],  # LeRobot parses it
        ["lerobot-train", f"--policy.path={act_dir}", "--policy.dim_model=32"],  # an ACT field
        ["claw-relabel", f"--policy.path={act_dir}", stage],  # not a lerobot CLI
        ["lerobot-train", f"--policy.path={tmp_path / 'missing'}", stage],  # LeRobot's own error
    ):
        assert check_policy_path_overrides(argv) is None, argv
    # The two-token form (`--policy.stage finetune`), and the value is dropped from the suggestion too.
    two_tokens = ["lerobot-train", "--policy.path", str(act_dir), "--policy.stage", "finetune"]
    with pytest.raises(SystemExit) as exit_info:
        check_policy_path_overrides(two_tokens)
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and "has no --policy.stage." in err, err
    assert f"--policy.stage: lerobot-train --policy.path {act_dir} --policy.push_to_hub=false\n" in err


def test_scratch_trains_everything_on_robot_actions(scratch_run):
    ckpt, proc = scratch_run
    config = json.loads((ckpt / "config.json").read_text())
    assert config["stage"] == "scratch" and config["normalization_mapping"]["ACTION"] == "MEAN_STD"
    learnable = int(re.search(r"num_learnable_params=(\d+)", proc.stderr + proc.stdout).group(1))
    total = int(re.search(r"num_total_params=(\d+)", proc.stderr + proc.stdout).group(1))
    assert learnable == total
    policy = ClawActPolicy.from_pretrained(ckpt)
    assert (
        policy.model.action_head.weight.shape == (2, 32) and type(policy.model.action_head) is torch.nn.Linear
    )


def make_ur5_like_dataset(root: Path, repo_id: str = "local/ur5_like") -> tuple[str, Path]:
    """Block-world frames with the claw_ur5 env's feature shapes (7-d state, 4-d action)."""
    from claw_dataset_tools.synthetic import render_block_world

    rng = np.random.default_rng(5)
    features = {
        CAMERA: {"dtype": "video", "shape": (64, 64, 3), "names": ["height", "width", "channels"]},
        "observation.state": {"dtype": "float32", "shape": (7,), "names": [f"s{i}" for i in range(7)]},
        "action": {"dtype": "float32", "shape": (4,), "names": [f"a{i}" for i in range(4)]},
    }
    dataset = LeRobotDataset.create(repo_id=repo_id, fps=10, features=features, root=root, use_videos=True)
    for _ in range(2):
        episode = render_block_world(rng, 16, 64)
        for t in range(16):
            state = rng.uniform(-1, 1, 7).astype(np.float32)
            dataset.add_frame(
                {
                    CAMERA: episode.frames[t],
                    "observation.state": state,
                    "action": np.tanh(state[:4]).astype(np.float32),
                    "task": "push the duck",
                }
            )
        dataset.save_episode()
    dataset.finalize()
    return repo_id, root


def test_finetuned_policy_runs_in_lerobot_eval_on_claw_ur5(pretrain_run, tmp_path):
    data = make_ur5_like_dataset(tmp_path / "ur5_like")
    train(data, tmp_path / "ft", f"--policy.path={pretrain_run[0]}", "--policy.stage=finetune", steps=2)
    out = tmp_path / "eval"
    run_cli(
        [
            "lerobot-eval",
            f"--policy.path={checkpoint(tmp_path / 'ft')}",
            "--env.type=claw_ur5",
            "--env.task=push_duck",
            "--env.episode_length=6",
            "--eval.n_episodes=1",
            "--eval.batch_size=1",
            "--eval.use_async_envs=false",
            "--policy.device=cpu",
            f"--output_dir={out}",
        ],
        timeout=600,
    )
    info = json.loads(next(out.rglob("eval_info.json")).read_text())
    # One push_duck episode: a score of 0 or 1 stage, and the aggregates are exactly that episode's.
    metrics, overall = info["per_task"][0]["metrics"], info["overall"]
    (score,), (success,) = metrics["sum_rewards"], metrics["successes"]
    assert score in (0.0, 1.0) and success == (score == 1.0), metrics
    assert overall["n_episodes"] == 1 and overall["avg_sum_reward"] == score
    assert overall["pc_success"] == 100.0 * success
