"""`claw-diagnose` on the checkpoint lerobot-train wrote: every meter in the JSON, the same figures
as the library call, and a clear error without a checkpoint."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from lerobot.configs.default import DatasetConfig
from lerobot.configs.policies import PreTrainedConfig
from lerobot_policy_claw.diagnostics import LATENT_METERS, SAMPLING_METERS
from lerobot_policy_claw.scripts.claw_diagnose import DiagnoseConfig, diagnose
from test_claw_train_cli import claw_cli, trained_run

pytestmark = pytest.mark.slow


def test_claw_diagnose_writes_every_meter(tmp_path_factory, tmp_path, block_world_dataset):
    repo_id, root = block_world_dataset
    model_dir = (
        trained_run(tmp_path_factory, block_world_dataset) / "checkpoints" / "000004" / "pretrained_model"
    )
    out = tmp_path / "meters" / "claw.json"
    proc = claw_cli(
        ["claw-diagnose", f"--policy.path={model_dir}", f"--dataset.repo_id={repo_id}", f"--dataset.root={root}",
         "--dataset.video_backend=pyav", "--num_samples=6", "--num_steps=3", "--batch_size=4", f"--output={out}"],
        timeout=600,
    )  # fmt: skip
    result = json.loads(out.read_text())
    for key in (*SAMPLING_METERS, *LATENT_METERS):
        assert math.isfinite(result[key]), key
        assert key in proc.stdout, key
    assert result["delta_psnr"] == pytest.approx(result["psnr_rollout"] - result["psnr_random"])
    assert result["leakage_psnr"] == pytest.approx(result["psnr_zonly"] - result["psnr_zonly_shuffled"])
    assert 1.0 <= result["latent_effective_rank"] <= 32.0 and result["latent_norm"] == pytest.approx(
        1.0, abs=1e-4
    )
    # Consecutive block-world frames differ only by the moving block: copying o_i is a strong baseline.
    assert result["psnr_copy_first"] > 15.0
    assert (result["num_samples"], result["num_steps"], result["train_step"]) == (6, 3, 4)
    assert result["image_key"] == "observation.images.front"

    # The library call behind the CLI gives the same figures (fixed seed: deterministic meters).
    cfg = DiagnoseConfig(
        dataset=DatasetConfig(repo_id=repo_id, root=str(root), video_backend="pyav"),
        policy=PreTrainedConfig.from_pretrained(model_dir),
        num_samples=6,
        num_steps=3,
        batch_size=4,
    )
    cfg.policy.pretrained_path = Path(model_dir)
    again = diagnose(cfg)
    for key in (*SAMPLING_METERS, *LATENT_METERS):
        assert again[key] == pytest.approx(result[key], abs=1e-4), key


def test_claw_diagnose_without_checkpoint_says_which_flag(block_world_dataset):
    repo_id, root = block_world_dataset
    proc = claw_cli(["claw-diagnose", f"--dataset.repo_id={repo_id}", f"--dataset.root={root}"], check=False)
    assert proc.returncode != 0 and "needs --policy.path" in proc.stderr
