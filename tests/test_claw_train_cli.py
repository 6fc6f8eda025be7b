"""`lerobot-train --policy.type=claw` end to end on the generated action-free block world: a saved
checkpoint, resume that keeps the step counter (δ continues), `--policy.path=` from a folder and
from a Hub id in the offline HF cache, and a too-long stride failing before the first step."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest
from conftest import run_cli
from safetensors.torch import load_file
from tiny_policies import TINY_CLAW_FLAGS

from lerobot_claw import adversarial_weight

pytestmark = pytest.mark.slow

TINY_FLAGS = [
    *TINY_CLAW_FLAGS,
    "--policy.image_size=16",
    "--policy.diagnostics_freq=2",
    "--policy.diagnostics_num_steps=2",
    "--policy.adversarial_steps=10",
]
LOOP_FLAGS = [
    "--policy.device=cpu",
    "--wandb.enable=false",
    "--num_workers=0",
    "--batch_size=4",
    "--log_freq=1",
]


def claw_cli(args: list[str], env: dict | None = None, **kwargs):
    """`run_cli` with one OpenMP thread: on a shared, oversubscribed CPU, torch's spinning worker
    threads made these tiny runs up to 20x slower; one thread loses nothing at these sizes."""
    return run_cli(args, env={"OMP_NUM_THREADS": "1", **(env or {})}, **kwargs)


def dataset_flags(dataset: tuple[str, Path]) -> list[str]:
    repo_id, root = dataset
    return [f"--dataset.repo_id={repo_id}", f"--dataset.root={root}", "--dataset.video_backend=pyav"]


def trained_run(tmp_path_factory, dataset: tuple[str, Path]) -> Path:
    """A 4-step tiny claw run with checkpoints at steps 2 and 4, trained once per test session."""
    out = tmp_path_factory.getbasetemp() / "claw_train_run"
    if not (out / "checkpoints" / "000004" / "pretrained_model" / "model.safetensors").is_file():
        shutil.rmtree(out, ignore_errors=True)
        proc = claw_cli(
            ["lerobot-train", "--policy.type=claw", *TINY_FLAGS, *dataset_flags(dataset), *LOOP_FLAGS,
             "--steps=4", "--save_freq=2", f"--output_dir={out}"],
            timeout=600,
        )  # fmt: skip
        (out / "train.log").write_text(proc.stdout + proc.stderr)
    return out


def saved_step(checkpoint: Path) -> int:
    return int(load_file(str(checkpoint / "pretrained_model" / "model.safetensors"))["train_step"])


def logged(log: str, step: int, key: str) -> float:
    match = re.search(rf"step:{step} .*?\b{key}:(-?[0-9.]+)", log)
    assert match, f"no {key} logged at step {step}"
    return float(match.group(1))


def test_train_end_to_end_writes_a_claw_checkpoint(tmp_path_factory, block_world_dataset):
    run = trained_run(tmp_path_factory, block_world_dataset)
    model_dir = run / "checkpoints" / "000004" / "pretrained_model"
    config = json.loads((model_dir / "config.json").read_text())
    assert config["type"] == "claw" and config["preset"] == "small" and config["image_size"] == 16
    assert config["image_key"] == "observation.images.front" and config["output_features"] == {}
    steps = json.loads((model_dir / "policy_preprocessor.json").read_text())["steps"]
    assert "claw/resize_images" in [s["registry_name"] for s in steps]
    assert saved_step(run / "checkpoints" / "000002") == 2 and saved_step(run / "checkpoints" / "000004") == 4
    log = (run / "train.log").read_text()
    for key in (
        "loss_cond",
        "loss_zonly",
        "delta",
        "psnr_rollout",
        "delta_psnr",
        "leakage_psnr",
        "latent_effective_rank",
    ):
        logged(log, 4, key)
    assert logged(log, 1, "delta") == 0.0
    assert logged(log, 4, "delta") == pytest.approx(adversarial_weight(3, 10), abs=1e-3)


def test_resume_keeps_the_step_counter(tmp_path_factory, block_world_dataset):
    run = trained_run(tmp_path_factory, block_world_dataset)
    config_path = run / "checkpoints" / "000004" / "pretrained_model" / "train_config.json"
    proc = claw_cli(
        ["lerobot-train", f"--config_path={config_path}", "--resume=true", "--steps=6"], timeout=600
    )
    log = proc.stdout + proc.stderr
    assert saved_step(run / "checkpoints" / "000006") == 6
    # The first resumed step uses the restored counter (4): δ continues instead of restarting at 0.
    assert logged(log, 5, "delta") == pytest.approx(adversarial_weight(4, 10), abs=1e-3)


def test_policy_path_from_folder_and_offline_hub_cache(tmp_path_factory, tmp_path, block_world_dataset):
    run = trained_run(tmp_path_factory, block_world_dataset)
    model_dir = run / "checkpoints" / "000002" / "pretrained_model"
    flags = [*dataset_flags(block_world_dataset), *LOOP_FLAGS, "--steps=1", "--save_freq=1"]
    claw_cli(
        ["lerobot-train", f"--policy.path={model_dir}", *flags, f"--output_dir={tmp_path / 'from_folder'}"]
    )
    assert saved_step(tmp_path / "from_folder" / "checkpoints" / "000001") == 3

    hf_home = tmp_path / "hf_home"
    rev = "fedcba9876543210fedcba9876543210fedcba98"
    repo = hf_home / "hub" / "models--claw-test--block_world"
    shutil.copytree(model_dir, repo / "snapshots" / rev)
    (repo / "refs").mkdir()
    (repo / "refs" / "main").write_text(rev)
    claw_cli(
        [
            "lerobot-train",
            "--policy.path=claw-test/block_world",
            *flags,
            f"--output_dir={tmp_path / 'from_hub'}",
        ],
        env={"HF_HOME": str(hf_home), "HF_HUB_OFFLINE": "1"},
    )
    assert saved_step(tmp_path / "from_hub" / "checkpoints" / "000001") == 3


def test_stride_longer_than_the_episodes_fails_before_training(tmp_path, block_world_dataset):
    out = tmp_path / "too_long"
    proc = claw_cli(
        ["lerobot-train", "--policy.type=claw", *TINY_FLAGS, "--policy.frame_stride=8", *dataset_flags(block_world_dataset),
         *LOOP_FLAGS, "--steps=2", f"--output_dir={out}"],
        check=False,
    )  # fmt: skip
    assert proc.returncode != 0
    assert (
        "longest episode has 24 frames" in proc.stderr and "--policy.frame_stride to at most 5" in proc.stderr
    )
    assert not (out / "checkpoints").exists()


@pytest.mark.parametrize(
    ("flag", "message"),
    [
        ("--policy.image_size=18", "not divisible by --policy.patch_size=4"),
        ("--policy.num_action_tokens=5", "max_action_tokens=4"),
    ],
)
def test_bad_numbers_fail_at_parse_time(tmp_path, block_world_dataset, flag, message):
    out = tmp_path / "bad"
    proc = claw_cli(
        ["lerobot-train", "--policy.type=claw", *TINY_FLAGS, flag, *dataset_flags(block_world_dataset), *LOOP_FLAGS,
         "--steps=2", f"--output_dir={out}"],
        check=False,
    )  # fmt: skip
    assert proc.returncode != 0 and message in proc.stderr
    assert not out.exists()
