"""`claw_act`'s checkpoint table (docs/reference/claw_act.md, "Checkpoint checks"), through the real `lerobot-train`.

The cells test_claw_act.py does not cover: a pretrain checkpoint given to `scratch`, a finetune
checkpoint given to `pretrain` / `scratch`, `--resume=true` of a finetune run (every tensor kept, the
step counter continued), and the rule that fine-tuning re-initialises the action head and the action
input projection even when their sizes match the checkpoint's. Plus every claw_act cell of the table
in-process through LeRobot's `make_policy`, the call lerobot-train makes.

This module trains its own 2-step pretrain and finetune runs (tiny dims) so that resuming cannot
touch the runs test_claw_act.py shares.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import run_cli
from lerobot.configs.policies import PreTrainedConfig
from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.policies.factory import make_policy
from safetensors.torch import load_file
from test_claw_act import CAMERA, TINY_ACT, checkpoint, make_latent_dataset, train

import lerobot_policy_claw  # noqa: F401  (registers the types, as the CLIs do)
from lerobot_policy_claw.claw_act.modeling_claw_act import ACTION_SPECIFIC_PREFIXES, CheckpointMismatchError

ACTION_SPECIFIC_KEYS = [
    "model.action_head.bias",
    "model.action_head.weight",
    "model.vae_encoder_action_input_proj.bias",
    "model.vae_encoder_action_input_proj.weight",
]


def make_robot_dataset_with_latent_sized_actions(root: Path, repo_id: str = "local/robot32"):
    """Image-only robot demos whose `action` happens to be 32-d, like the latents, but not unit-norm.

    Fine-tuning a pretrain checkpoint on it changes no tensor's shape, so only the stage rule can make
    the action head and the action input projection fresh.
    """
    from claw_dataset_tools.synthetic import render_block_world

    rng = np.random.default_rng(11)
    projection = rng.normal(size=(2, 32))
    features = {
        CAMERA: {"dtype": "video", "shape": (64, 64, 3), "names": ["height", "width", "channels"]},
        "action": {"dtype": "float32", "shape": (32,), "names": [f"a{i}" for i in range(32)]},
    }
    dataset = LeRobotDataset.create(repo_id=repo_id, fps=10, features=features, root=root, use_videos=True)
    for _ in range(2):
        episode = render_block_world(rng, 12, 64)
        actions = (episode.actions @ projection + 0.5).astype(np.float32)
        for t in range(12):
            dataset.add_frame({CAMERA: episode.frames[t], "action": actions[t], "task": "push"})
        dataset.save_episode()
    dataset.finalize()
    return repo_id, root


@pytest.fixture(scope="module")
def latent_data(tmp_path_factory):
    return make_latent_dataset(tmp_path_factory.mktemp("ckpt") / "latent_world", episodes=2, length=12)


@pytest.fixture(scope="module")
def pretrain_ckpt(latent_data, tmp_path_factory):
    out = tmp_path_factory.mktemp("ckpt") / "pretrain"
    train(latent_data, out, "--policy.type=claw_act", *TINY_ACT, steps=2)
    return checkpoint(out)


@pytest.fixture(scope="module")
def finetune_out(pretrain_ckpt, block_world_with_actions, tmp_path_factory):
    """The output dir of a 2-step fine-tune (lr 1e-3) from `pretrain_ckpt` on 2-d robot actions + state."""
    out = tmp_path_factory.mktemp("ckpt") / "finetune"
    train(
        block_world_with_actions,
        out,
        f"--policy.path={pretrain_ckpt}",
        "--policy.stage=finetune",
        "--policy.optimizer_lr=1e-3",
        steps=2,
    )
    return out


def refused(proc, message: str) -> None:
    """lerobot-train stopped with `message` (the CheckpointMismatchError) before saving anything."""
    err = proc.stderr
    assert proc.returncode != 0, proc.stdout[-2000:] + err[-3000:]
    assert "CheckpointMismatchError" in err and message in err, err[-3000:]


def test_lerobot_train_refuses_a_pretrain_checkpoint_for_scratch(
    pretrain_ckpt, block_world_with_actions, tmp_path
):
    out = tmp_path / "scratch_from_pretrain"
    flags = [f"--policy.path={pretrain_ckpt}", "--policy.stage=scratch"]
    proc = train(block_world_with_actions, out, *flags, steps=2, check=False)
    refused(
        proc,
        "--policy.stage=scratch trains from a fresh initialisation, but a checkpoint "
        f"({pretrain_ckpt}, stage 'pretrain') was given. Use `--policy.type=claw_act --policy.stage=scratch` "
        "without --policy.path",
    )
    assert not (out / "checkpoints").exists()


@pytest.mark.parametrize("stage", ["pretrain", "scratch"])
def test_lerobot_train_refuses_a_finetune_checkpoint_for_another_stage(
    stage, finetune_out, latent_data, block_world_with_actions, tmp_path
):
    ckpt = checkpoint(finetune_out)
    # Continuing "pretraining" would be done on latents; a scratch baseline on the robot demos.
    data = latent_data if stage == "pretrain" else block_world_with_actions
    out = tmp_path / f"{stage}_from_finetune"
    proc = train(data, out, f"--policy.path={ckpt}", f"--policy.stage={stage}", steps=2, check=False)
    if stage == "pretrain":
        message = (
            f"{ckpt} is a 'finetune' claw_act checkpoint; --policy.stage=pretrain predicts latent "
            "actions and only continues a pretrain checkpoint."
        )
    else:
        message = (
            f"--policy.stage=scratch trains from a fresh initialisation, but a checkpoint ({ckpt}, stage "
            "'finetune') was given."
        )
    refused(proc, message)
    assert not (out / "checkpoints").exists()


def test_lerobot_train_resumes_a_finetune_run(finetune_out, pretrain_ckpt, tmp_path):
    """`--resume=true` loads every tensor of the finetune checkpoint (no head swap), goes on from step 2."""
    run = tmp_path / "finetune_copy"
    shutil.copytree(finetune_out, run, symlinks=True)  # the module's run stays as it is
    before_dir = checkpoint(run).resolve()
    before = load_file(before_dir / "model.safetensors")
    proc = run_cli(
        [
            "lerobot-train",
            f"--config_path={before_dir / 'train_config.json'}",
            "--resume=true",
            "--steps=4",
            f"--output_dir={run}",
        ],
        timeout=600,
    )
    log = proc.stdout + proc.stderr
    steps = [int(s) for s in re.findall(r"\bstep:(\d+)\b", log)]
    assert steps and min(steps) > 2 and max(steps) == 4, steps  # counted on from 2, not from 0
    last = checkpoint(run).parent
    assert last.resolve().name == "000004"
    assert json.loads((last / "training_state" / "training_step.json").read_text())["step"] == 4
    config = json.loads((checkpoint(run) / "config.json").read_text())
    assert config["stage"] == "finetune"

    after = load_file(checkpoint(run) / "model.safetensors")
    assert after.keys() == before.keys()
    # Two Adam steps at lr 1e-3 move a tensor by a few 1e-3 at most: every tensor, heads included, is
    # the checkpoint's, continued (a re-initialised head is ~0.1 away). The backbone is still frozen.
    for key, value in before.items():
        assert torch.allclose(after[key], value, atol=1e-2, rtol=0), key
        if key.startswith("model.backbone."):
            assert torch.equal(after[key], value), key
    assert not torch.equal(after["model.action_head.weight"], before["model.action_head.weight"])  # trained
    # ... and the frozen backbone is still the pretrain checkpoint's.
    pretrained = load_file(pretrain_ckpt / "model.safetensors")
    assert all(torch.equal(after[k], v) for k, v in pretrained.items() if k.startswith("model.backbone."))
    assert "re-initialised" not in log  # the same-stage load, not the pretrain -> finetune head swap
    # The copy was resumed, not the module's run.
    assert checkpoint(finetune_out).parent.resolve().name == "000002"


def test_finetune_reinitialises_the_action_head_even_when_sizes_match(pretrain_ckpt, tmp_path):
    """32-d robot actions: every shape equals the pretrain checkpoint's, the action tensors are still new.

    One lerobot-train step at lr 1e-9 leaves every tensor at its value after loading (Adam moves each
    by about the lr), so the saved checkpoint shows what was loaded and what was re-initialised. The
    fine-tune gets another `--seed` than the pretrain run: with the same seed and the same shapes the
    fresh head is drawn exactly as the pretrain run's initial head was, which its 2 steps at lr 1e-4
    have moved by only ~2e-4.
    """
    data = make_robot_dataset_with_latent_sized_actions(tmp_path / "robot32")
    out = tmp_path / "ft32"
    proc = train(
        data,
        out,
        f"--policy.path={pretrain_ckpt}",
        "--policy.stage=finetune",
        "--policy.optimizer_lr=1e-9",
        "--seed=7",
        steps=1,
    )
    before = load_file(pretrain_ckpt / "model.safetensors")
    after = load_file(checkpoint(out) / "model.safetensors")
    assert after.keys() == before.keys()
    assert all(after[k].shape == v.shape for k, v in before.items())  # nothing changed size
    assert sorted(k for k in before if k.startswith(ACTION_SPECIFIC_PREFIXES)) == ACTION_SPECIFIC_KEYS

    for key, value in before.items():
        if key in ACTION_SPECIFIC_KEYS:
            # Fresh: far from the latent head (a copy moved by 1e-9 would be within 1e-6).
            assert (after[key] - value).abs().max() > 1e-2, key
        else:
            assert torch.allclose(after[key], value, atol=1e-6, rtol=0), key
    # The log line names exactly the re-initialised tensors.
    line = r"claw_act finetune from (\S+): loaded (\d+) tensors, re-initialised (\d+): (\[[^\]]*\])"
    match = re.search(line, proc.stderr + proc.stdout)
    assert match, (proc.stderr + proc.stdout)[-3000:]
    assert match.group(1) == str(pretrain_ckpt)
    assert int(match.group(2)) == len(before) - 4 and int(match.group(3)) == 4
    assert eval(match.group(4)) == ACTION_SPECIFIC_KEYS  # noqa: S307  (a list of names we printed)
    config = json.loads((checkpoint(out) / "config.json").read_text())
    assert config["normalization_mapping"]["ACTION"] == "MEAN_STD" and config["stage"] == "finetune"


# Every claw_act row of the table, from Python through make_policy (what lerobot-train calls): the
# stage a checkpoint is given to -> None (loads) or the start of the refusal.
TABLE = {
    ("pretrain", "pretrain"): None,
    ("pretrain", "finetune"): None,
    ("pretrain", "scratch"): "--policy.stage=scratch trains from a fresh initialisation",
    ("finetune", "pretrain"): "is a 'finetune' claw_act checkpoint; --policy.stage=pretrain predicts latent",
    ("finetune", "finetune"): None,
    ("finetune", "scratch"): "--policy.stage=scratch trains from a fresh initialisation",
    ("scratch", "pretrain"): "is a 'scratch' claw_act checkpoint; --policy.stage=pretrain predicts latent",
    ("scratch", "finetune"): "--policy.stage=finetune starts from a claw_act *pretrain* checkpoint",
    ("scratch", "scratch"): None,
}


def test_checkpoint_table_cells_through_make_policy(
    pretrain_ckpt, finetune_out, latent_data, block_world_with_actions, tmp_path
):
    from lerobot_policy_claw.claw_act.modeling_claw_act import ClawActPolicy

    # A scratch checkpoint without a training run: a fresh scratch policy saved as LeRobot saves one.
    robot_meta = LeRobotDatasetMetadata(*block_world_with_actions)
    scratch_cfg = PreTrainedConfig.from_pretrained(
        checkpoint(finetune_out), cli_overrides=["--stage=scratch"]
    )
    scratch_dir = tmp_path / "scratch_ckpt"
    ClawActPolicy(scratch_cfg).save_pretrained(scratch_dir)
    ckpts = {"pretrain": pretrain_ckpt, "finetune": checkpoint(finetune_out), "scratch": scratch_dir}
    metas = {"latent": LeRobotDatasetMetadata(*latent_data), "robot": robot_meta}

    for (ckpt_stage, stage), message in TABLE.items():
        path = ckpts[ckpt_stage]
        cfg = PreTrainedConfig.from_pretrained(path, cli_overrides=[f"--stage={stage}"])
        cfg.pretrained_path = path
        meta = metas["latent" if stage == "pretrain" else "robot"]  # pretrain runs on latents
        if message is None:
            policy = make_policy(cfg, ds_meta=meta)
            saved = load_file(Path(path) / "model.safetensors")
            own = policy.state_dict()
            if ckpt_stage == stage:  # evaluate / resume: everything loaded
                assert all(torch.equal(own[k], v) for k, v in saved.items()), (ckpt_stage, stage)
            else:  # the head swap: the action tensors new, the backbone the checkpoint's
                assert set(ACTION_SPECIFIC_KEYS) <= set(policy.reinitialised_keys), policy.reinitialised_keys
                backbone = [k for k in saved if k.startswith("model.backbone.")]
                assert backbone and all(torch.equal(own[k], saved[k]) for k in backbone)
        else:
            with pytest.raises(CheckpointMismatchError, match=re.escape(message)) as info:
                make_policy(cfg, ds_meta=meta)
            assert str(path) in str(info.value), (ckpt_stage, stage, str(info.value))
