"""`claw_latent_bc`, the paper's π(z | o): the L1 fit on a fixed batch, the latent space it follows,
and one real `lerobot-train` run on a tiny relabelled-like dataset (no ImageNet download)."""

from __future__ import annotations

import json
import math
import re
from types import SimpleNamespace

import pytest
import torch
from conftest import run_cli
from lerobot.configs.types import FeatureType, PolicyFeature
from test_claw_act import CAMERA, checkpoint, load_with_processors, make_latent_dataset, observation

from lerobot_policy_claw.claw_latent_bc.configuration_claw_latent_bc import ClawLatentBCConfig
from lerobot_policy_claw.claw_latent_bc.modeling_claw_latent_bc import ClawLatentBCPolicy

LOG_LINE = re.compile(r"step:(\d+) .*?\bloss:([0-9.]+)")


def tiny_config(**kw) -> ClawLatentBCConfig:
    return ClawLatentBCConfig(
        input_features={CAMERA: PolicyFeature(type=FeatureType.VISUAL, shape=(3, 32, 32))},
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(8,))},
        pretrained_backbone_weights=None, image_size=32, device="cpu", **kw)


def relabel_meta(tmp_path, unit_norm: bool):
    (tmp_path / "meta").mkdir(parents=True, exist_ok=True)
    (tmp_path / "meta" / "claw_relabel.json").write_text(json.dumps({"latent_unit_norm": unit_norm}))
    return SimpleNamespace(root=tmp_path)


def test_l1_loss_falls_on_a_fixed_batch():
    torch.manual_seed(0)
    policy = ClawLatentBCPolicy(tiny_config(unit_norm=True))
    batch = {CAMERA: torch.rand(6, 3, 32, 32), "action": torch.nn.functional.normalize(torch.randn(6, 8), dim=-1)}
    opt = torch.optim.Adam(policy.parameters(), lr=1e-3)
    losses = []
    for _ in range(15):
        loss, info = policy.forward(batch)
        assert info["l1"] == pytest.approx(float(loss.detach())) and math.isfinite(info["cos"])
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss))
    assert losses[-1] < 0.6 * losses[0], losses
    # The loss is the mean absolute error to the target latent.
    policy.eval()
    pred = policy.select_action({CAMERA: batch[CAMERA]})
    assert float(policy.forward(batch)[0]) == pytest.approx(float((pred - batch["action"]).abs().mean()), rel=1e-5)


@pytest.mark.parametrize("unit_norm", [True, False])
def test_latent_space_follows_the_relabelled_dataset(tmp_path, unit_norm):
    config = tiny_config()
    assert config.unit_norm is None
    policy = ClawLatentBCPolicy(config, dataset_meta=relabel_meta(tmp_path, unit_norm)).eval()
    assert policy.config.unit_norm is unit_norm  # resolved, so the checkpoint's config keeps it
    norms = policy.select_action({CAMERA: torch.rand(4, 3, 40, 40)}).norm(dim=-1)  # any size: resized to 32
    assert torch.allclose(norms, torch.ones(4), atol=1e-5) == unit_norm
    assert policy.config.get_optimizer_preset().lr == 1e-4


def test_lerobot_train_writes_a_checkpoint_that_predicts_latents(tmp_path):
    data = make_latent_dataset(tmp_path / "latents", episodes=2, length=12)
    relabel_meta(data[1], True)
    out = tmp_path / "bc"
    proc = run_cli(["lerobot-train", "--policy.type=claw_latent_bc", "--policy.pretrained_backbone_weights=null",
                    f"--dataset.repo_id={data[0]}", f"--dataset.root={data[1]}", "--dataset.video_backend=pyav",
                    "--policy.device=cpu", "--wandb.enable=false", "--num_workers=0", "--steps=4", "--batch_size=4",
                    "--log_freq=1", "--save_freq=4", f"--output_dir={out}"], timeout=600)
    steps = [int(s) for s, _ in LOG_LINE.findall(proc.stdout + proc.stderr)]
    assert steps[-1] == 4
    saved = json.loads((checkpoint(out) / "config.json").read_text())
    assert saved["type"] == "claw_latent_bc" and saved["unit_norm"] is True and saved["pretrained_backbone_weights"] is None
    policy, pre, post = load_with_processors(checkpoint(out))
    assert isinstance(policy, ClawLatentBCPolicy)
    z = post(policy.select_action(pre(observation(data, 3))))
    assert z.shape == (1, 32) and torch.allclose(z.norm(dim=-1), torch.ones(1), atol=1e-5)
