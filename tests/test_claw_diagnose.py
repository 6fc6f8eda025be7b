"""`claw-diagnose` on the checkpoint lerobot-train wrote: every meter in the JSON, the same figures
as the library call, the action probe on a dataset with actions (absent without), and a clear error
without a checkpoint."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from lerobot.configs.default import DatasetConfig
from lerobot.configs.policies import PreTrainedConfig
from test_claw_train_cli import claw_cli, trained_run

from lerobot_policy_claw.claw.diagnostics import LATENT_METERS, SAMPLING_METERS
from lerobot_policy_claw.diagnose.action_probe import PROBE_KEYS, pair_starts, pair_targets
from lerobot_policy_claw.diagnose.cli import DiagnoseConfig, diagnose

pytestmark = pytest.mark.slow


def test_claw_diagnose_writes_every_meter(tmp_path_factory, tmp_path, block_world_dataset):
    repo_id, root = block_world_dataset
    model_dir = (
        trained_run(tmp_path_factory, block_world_dataset) / "checkpoints" / "000004" / "pretrained_model"
    )
    out = tmp_path / "meters" / "claw.json"
    proc = claw_cli(
        ["claw-diagnose", f"--policy.path={model_dir}", f"--dataset.repo_id={repo_id}", f"--dataset.root={root}",
         "--dataset.video_backend=pyav", "--num_samples=6", "--num_steps=3", "--batch_size=4", f"--output={out}",
         "--policy.sampler=dpmpp_2m"],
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
    assert result["sampler"] == "dpmpp_2m" and "3 dpmpp_2m ODE steps" in proc.stdout  # the flag reached it
    assert result["image_key"] == "observation.images.front"
    # No action column: no probe keys, and a note that says why.
    assert not set(PROBE_KEYS) & set(result)
    assert "has no 'action' column" in result["action_probe_note"] and "--record_actions=true" in proc.stdout
    # The fresh z-only decoder is opt-in: neither its figures nor a note by default.
    assert "zonly_decoder" not in result and "zonly_decoder_note" not in result

    # The library call behind the CLI gives the same figures (fixed seed: deterministic meters).
    cfg = DiagnoseConfig(
        dataset=DatasetConfig(repo_id=repo_id, root=str(root), video_backend="pyav"),
        policy=PreTrainedConfig.from_pretrained(model_dir, cli_overrides=["--sampler=dpmpp_2m"]),
        num_samples=6,
        num_steps=3,
        batch_size=4,
    )
    cfg.policy.pretrained_path = Path(model_dir)
    again = diagnose(cfg)
    for key in (*SAMPLING_METERS, *LATENT_METERS):
        assert again[key] == pytest.approx(result[key], abs=1e-4), key


def _small_probe_run(tmp_path_factory, dataset) -> Path:
    return trained_run(tmp_path_factory, dataset) / "checkpoints" / "000004" / "pretrained_model"


def _small_probe_cli(model_dir: Path, dataset, out: Path, *flags: str):
    """claw-diagnose with 2 clips, 2 ODE steps and at most 40 probe pairs, writing `out`."""
    repo_id, root = dataset
    return claw_cli(
        ["claw-diagnose", f"--policy.path={model_dir}", f"--dataset.repo_id={repo_id}", f"--dataset.root={root}",
         "--dataset.video_backend=pyav", "--num_samples=2", "--num_steps=2", "--max_probe_pairs=40", *flags,
         f"--output={out}"],
        timeout=600,
    )  # fmt: skip


def test_claw_diagnose_fresh_zonly_decoder_on_action_free_play(tmp_path_factory, tmp_path, block_world_dataset):
    """`--zonly_decoder_steps` trains fresh decoders on 3 of the 4 episodes and scores the 4th; frames only."""
    repo_id, root = block_world_dataset
    model_dir, out = _small_probe_run(tmp_path_factory, block_world_dataset), tmp_path / "zonly.json"
    proc = _small_probe_cli(model_dir, block_world_dataset, out, "--zonly_decoder_steps=3", "--zonly_decoder_seeds=2",
                            "--zonly_decoder_batch_size=4", "--seed=5")  # fmt: skip
    zd = json.loads(out.read_text())["zonly_decoder"]
    assert [r["seed"] for r in zd["per_seed"]] == [5, 6] and (zd["steps"], zd["batch_size"], zd["num_steps"]) == (3, 4, 2)
    for r in zd["per_seed"]:
        assert all(math.isfinite(r[k]) for k in ("leak_psnr", "psnr_true", "psnr_shuffled", "loss_gain")), r
        assert r["leak_psnr"] == pytest.approx(r["psnr_true"] - r["psnr_shuffled"])
    assert zd["leak_psnr"] == pytest.approx(np.mean([r["leak_psnr"] for r in zd["per_seed"]]))
    assert zd["loss_gain_std"] == pytest.approx(np.std([r["loss_gain"] for r in zd["per_seed"]], ddof=1))
    assert math.isfinite(zd["own_leak_psnr"]) and math.isfinite(zd["own_loss_gain"])
    assert zd["n_train_pairs"] + zd["n_test_pairs"] == 40 and (zd["n_train_episodes"], zd["n_test_episodes"]) == (3, 1)
    assert zd["lr"] == json.loads((model_dir / "config.json").read_text())["optimizer_lr"]
    assert "zonly_decoder leak" in proc.stdout and "own world model leak" in proc.stdout

    # One episode leaves nothing to hold out: a note, not a crash.
    cfg = DiagnoseConfig(
        dataset=DatasetConfig(repo_id=repo_id, root=str(root), episodes=[0], video_backend="pyav"),
        policy=PreTrainedConfig.from_pretrained(model_dir), num_samples=2, num_steps=2, zonly_decoder_steps=2,
    )  # fmt: skip
    cfg.policy.pretrained_path = Path(model_dir)
    result = diagnose(cfg)
    assert "zonly_decoder" not in result and "at least 2 episodes" in result["zonly_decoder_note"]

    bad = claw_cli(["claw-diagnose", f"--policy.path={model_dir}", f"--dataset.repo_id={repo_id}",
                    f"--dataset.root={root}", "--zonly_decoder_steps=-1"], check=False)  # fmt: skip
    assert bad.returncode == 2 and "--zonly_decoder_steps=-1 must be >= 0" in bad.stderr


@pytest.mark.parametrize("objective", ["lapo", "adaworld"])
def test_zonly_decoder_needs_a_diffusion_world_model(objective):
    """LAPO and AdaWorld stage 1 predict in one shot: the meter says so instead of training a decoder."""
    from lerobot.configs.types import FeatureType, PolicyFeature
    from tiny_policies import TINY_CLAW_KW

    from lerobot_policy_claw.claw.configuration_claw import ClawConfig
    from lerobot_policy_claw.claw.modeling_claw import ClawPolicy
    from lerobot_policy_claw.diagnose.zonly_probe import zonly_decoder_probe

    features = {"observation.images.front": PolicyFeature(FeatureType.VISUAL, (3, 16, 16))}
    policy = ClawPolicy(ClawConfig(**TINY_CLAW_KW, objective=objective, image_size=16, device="cpu",
                                   input_features=features))  # fmt: skip
    result = zonly_decoder_probe(policy, None, None, steps=1, seeds=1, batch_size=2, max_pairs=8, num_steps=1)
    assert set(result) == {"zonly_decoder_note"} and "no diffusion world model" in result["zonly_decoder_note"]


def test_claw_diagnose_without_checkpoint_says_which_flag(block_world_dataset):
    repo_id, root = block_world_dataset
    proc = claw_cli(["claw-diagnose", f"--dataset.repo_id={repo_id}", f"--dataset.root={root}"], check=False)
    assert proc.returncode != 0 and "needs --policy.path" in proc.stderr


def _finite_per_dim(values: dict, names: list[str]) -> None:
    assert list(values) == names
    assert all(v is not None and math.isfinite(v) for v in values.values()), values


def test_claw_diagnose_action_probe_on_a_dataset_with_actions(tmp_path_factory, tmp_path, block_world_with_actions):
    """The block world with `action` (vx, vy) and `observation.state` (x, y): 4 episodes x 24 frames."""
    repo_id, root = block_world_with_actions
    model_dir, out = _small_probe_run(tmp_path_factory, block_world_with_actions), tmp_path / "probe.json"
    proc = _small_probe_cli(model_dir, block_world_with_actions, out)
    result = json.loads(out.read_text())
    probe, anchor, leak = result["action_probe"], result["pixel_anchor"], result["leakage_probe"]
    for values in (probe["r2"], probe["nn_error"], probe["nn_error_chance"], anchor["r2"]):
        _finite_per_dim(values, ["vx", "vy"])
    for values in (leak["r2"], leak["pixel_anchor_r2"]):
        _finite_per_dim(values, ["x", "y"])
    assert probe["mean_r2_xyz"] == pytest.approx(np.mean(list(probe["r2"].values())))  # < 3 dims: all of them
    # latent_dim components, capped at the rank of the train pairs the PCA is fitted on.
    assert anchor["pca_components"] == min(32, probe["n_train_pairs"] - 1) and anchor["image_size"] == 16
    assert probe["frame_stride"] == 1
    assert probe["n_train_pairs"] + probe["n_test_pairs"] == 40  # 92 pairs subsampled evenly
    assert (probe["n_train_episodes"], probe["n_test_episodes"]) == (3, 1)
    assert "action_probe_note" not in result
    # 4-fold cross-validation over the 4 episodes: every pair tested once; the folds' pair-weighted
    # mean is the pooled out-of-fold R², per dimension and so for the headline.
    for cv, names in ((probe["cv"], ["vx", "vy"]), (anchor["cv"], ["vx", "vy"]), (leak["cv"], ["x", "y"]),
                      (leak["pixel_anchor_cv"], ["x", "y"])):  # fmt: skip
        assert cv["folds"] == 4 and len(cv["values"]) == 4 and sum(cv["test_pairs"]) == 40, cv
        _finite_per_dim(cv["r2"], names)
        weights = np.array(cv["test_pairs"]) / 40
        assert cv["pooled"] == pytest.approx(float(np.dot(weights, cv["values"])), abs=1e-5)
        assert cv["pooled"] == pytest.approx(np.mean(list(cv["r2"].values())), abs=1e-6)
        assert cv["std"] == pytest.approx(np.std(cv["values"], ddof=1))
    assert "4-fold over episodes" in proc.stdout
    for text in ("action_probe R²", "pixel_anchor R²", "leakage_probe R²", "NN lookup"):
        assert text in proc.stdout, text

    # Every pair by default: 4 episodes x 23 pairs, the last episode held out.
    cfg = DiagnoseConfig(
        dataset=DatasetConfig(repo_id=repo_id, root=str(root), video_backend="pyav"),
        policy=PreTrainedConfig.from_pretrained(model_dir), num_samples=2, num_steps=2,
    )  # fmt: skip
    cfg.policy.pretrained_path = Path(model_dir)
    again = diagnose(cfg)["action_probe"]
    assert (again["n_train_pairs"], again["n_test_pairs"]) == (69, 23)
    cfg.probe_folds = 0  # no cross-validation
    assert "cv" not in diagnose(cfg)["action_probe"]
    with pytest.raises(ValueError, match="--probe_folds=1: use 0"):
        DiagnoseConfig(dataset=cfg.dataset, policy=cfg.policy, probe_folds=1)


def test_both_probe_meters_decode_the_pairs_once(tmp_path_factory, block_world_with_actions, monkeypatch):
    """With the action probe and the z-only decoder on, each episode is decoded once, and both meters give
    what they give when each reads the pairs itself."""
    from lerobot_policy_claw.diagnose import action_probe as probe_module

    repo_id, root = block_world_with_actions
    model_dir = _small_probe_run(tmp_path_factory, block_world_with_actions)
    calls = []
    decode = probe_module._FrameReader.episode
    monkeypatch.setattr(probe_module._FrameReader, "episode", lambda self, *a: calls.append(a[0]) or decode(self, *a))

    def run(**flags):
        calls.clear()
        cfg = DiagnoseConfig(
            dataset=DatasetConfig(repo_id=repo_id, root=str(root), video_backend="pyav"),
            policy=PreTrainedConfig.from_pretrained(model_dir), num_samples=2, num_steps=2, max_probe_pairs=40,
            zonly_decoder_seeds=1, zonly_decoder_batch_size=4, **flags,
        )  # fmt: skip
        cfg.policy.pretrained_path = Path(model_dir)
        return diagnose(cfg), list(calls)

    both, decoded = run(zonly_decoder_steps=2)
    assert sorted(decoded) == [0, 1, 2, 3], decoded  # one decode per episode, for the two meters
    probe_only, decoded = run()
    assert sorted(decoded) == [0, 1, 2, 3]
    for key in PROBE_KEYS:
        assert both[key] == probe_only[key], key
    # The z-only decoder reading the pairs itself (the action probe off: a dataset without `action`).
    monkeypatch.setattr(probe_module, "ACTION", "no_such_column")
    monkeypatch.setattr("lerobot_policy_claw.diagnose.cli.ACTION", "no_such_column")
    alone, decoded = run(zonly_decoder_steps=2)
    assert sorted(decoded) == [0, 1, 2, 3] and "action_probe_note" in alone
    figures = ("leak_psnr", "loss_gain", "own_leak_psnr", "own_loss_gain", "n_train_pairs", "n_test_pairs")
    for key in figures:
        assert both["zonly_decoder"][key] == pytest.approx(alone["zonly_decoder"][key], abs=1e-5), key


def test_bare_saved_policy_gets_fresh_processors(tmp_path, block_world_with_actions):
    """A `save_pretrained` folder without processor files is measured with fresh claw processors."""
    from lerobot.configs.types import FeatureType, PolicyFeature
    from tiny_policies import TINY_CLAW_KW

    from lerobot_policy_claw.claw.configuration_claw import ClawConfig
    from lerobot_policy_claw.claw.modeling_claw import ClawPolicy

    repo_id, root = block_world_with_actions
    torch.manual_seed(0)
    features = {"observation.images.front": PolicyFeature(FeatureType.VISUAL, (3, 64, 64))}
    ClawPolicy(ClawConfig(**TINY_CLAW_KW, image_size=16, frame_stride=2, device="cpu", input_features=features)
               ).save_pretrained(tmp_path / "bare")  # fmt: skip
    cfg = DiagnoseConfig(
        dataset=DatasetConfig(repo_id=repo_id, root=str(root), video_backend="pyav"),
        policy=PreTrainedConfig.from_pretrained(tmp_path / "bare"), num_samples=2, num_steps=2,
    )  # fmt: skip
    cfg.policy.pretrained_path = tmp_path / "bare"
    probe = diagnose(cfg)["action_probe"]
    # Stride 2: 22 pairs per 24-frame episode.
    assert probe["frame_stride"] == 2 and probe["n_train_pairs"] + probe["n_test_pairs"] == 4 * 22


def test_probe_pairs_stay_inside_episodes_and_average_their_window():
    episodes = np.array([0, 0, 0, 0, 1, 1, 1, 2, 2])
    frames = np.array([0, 1, 2, 3, 0, 1, 2, 0, 1])
    assert pair_starts(episodes, frames, 1, 100).tolist() == [0, 1, 2, 4, 5, 7]
    assert pair_starts(episodes, frames, 2, 100).tolist() == [0, 1, 4]
    assert pair_starts(episodes, frames, 4, 100).tolist() == []
    assert pair_starts(episodes, frames, 1, 3).tolist() == [0, 2, 7]  # evenly subsampled
    actions = torch.arange(18, dtype=torch.float64).reshape(9, 2)
    assert pair_targets(actions, np.array([0, 4]), 2).tolist() == [[1.0, 2.0], [9.0, 10.0]]


def test_claw_diagnose_refuses_a_non_claw_checkpoint(tmp_path, block_world_dataset):
    from lerobot.policies.act.configuration_act import ACTConfig

    repo_id, root = block_world_dataset
    act_dir = tmp_path / "act_ckpt"
    ACTConfig(pretrained_backbone_weights=None, push_to_hub=False).save_pretrained(act_dir)
    proc = claw_cli(
        ["claw-diagnose", f"--policy.path={act_dir}", f"--dataset.repo_id={repo_id}", f"--dataset.root={root}"],
        check=False,
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert f"--policy.path={act_dir} is a 'act' checkpoint; claw-diagnose needs a claw one" in proc.stderr


def test_claw_diagnose_names_a_camera_the_dataset_lacks(tmp_path_factory, block_world_dataset):
    repo_id, root = block_world_dataset
    model_dir = (
        trained_run(tmp_path_factory, block_world_dataset) / "checkpoints" / "000004" / "pretrained_model"
    )
    proc = claw_cli(
        ["claw-diagnose", f"--policy.path={model_dir}", "--policy.image_key=observation.images.wrist",
         f"--dataset.repo_id={repo_id}", f"--dataset.root={root}"],
        check=False,
    )  # fmt: skip
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert "claw-diagnose: error: --policy.image_key=observation.images.wrist is not a camera of the dataset" in proc.stderr
    assert "cameras: ['observation.images.front']" in proc.stderr
