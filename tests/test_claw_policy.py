"""The `claw` LeRobot type in-process: registration, config presets and checks, forward, encode /
rollout, the step counter, save/load (folder and offline Hub cache) and the resize processor step."""

from __future__ import annotations

import math
import shutil

import pytest
import torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, PipelineFeatureType, PolicyFeature
from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.factory import (
    get_policy_class,
    make_policy,
    make_policy_config,
    make_pre_post_processors,
)
from lerobot.processor import ProcessorStepRegistry
from tiny_policies import TINY_CLAW_KW

import lerobot_policy_claw  # noqa: F401  (registers the types, as the CLIs do)
from lerobot_claw import adversarial_weight
from lerobot_policy_claw.claw.configuration_claw import ClawConfig, ClawConfigError
from lerobot_policy_claw.claw.diagnostics import LATENT_METERS, SAMPLING_METERS
from lerobot_policy_claw.claw.modeling_claw import ClawPolicy
from lerobot_policy_claw.claw.processor_claw import ClawResizeImagesProcessorStep, resize_frames

CAM = "observation.images.front"
# Smaller than the small preset still, so each test runs in well under a second of model time.
TINY = dict(**TINY_CLAW_KW, image_size=16, device="cpu")


def tiny_config(**overrides) -> ClawConfig:
    return ClawConfig(
        **{**TINY, "input_features": {CAM: PolicyFeature(FeatureType.VISUAL, (3, 64, 64))}, **overrides}
    )


def clip_batch(b: int = 4, c: int = 4, size: int = 64, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {
        CAM: torch.rand(b, c + 1, 3, size, size, generator=g),
        f"{CAM}_is_pad": torch.zeros(b, c + 1, dtype=torch.bool),
    }


def test_registration_resolves_claw():
    assert get_policy_class("claw") is ClawPolicy
    cfg = make_policy_config("claw", **TINY)
    assert isinstance(cfg, ClawConfig) and cfg.type == "claw" and ClawPolicy.name == "claw"
    assert ProcessorStepRegistry.get("claw/resize_images") is ClawResizeImagesProcessorStep
    cfg.input_features = {CAM: PolicyFeature(FeatureType.VISUAL, (3, 64, 64))}
    pre, post = make_pre_post_processors(cfg)
    names = [type(s).__name__ for s in pre.steps]
    assert names == [
        "RenameObservationsProcessorStep",
        "AddBatchDimensionProcessorStep",
        "DeviceProcessorStep",
        "ClawResizeImagesProcessorStep",
        "NormalizerProcessorStep",
    ]
    assert [type(s).__name__ for s in post.steps] == ["UnnormalizerProcessorStep", "DeviceProcessorStep"]


def test_defaults_are_the_paper_table():
    cfg = ClawConfig()
    assert (cfg.optimizer_lr, cfg.optimizer_weight_decay, tuple(cfg.optimizer_betas)) == (
        3e-4,
        0.03,
        (0.99, 0.99),
    )
    assert (cfg.optimizer_warmup_steps, cfg.adversarial_steps, cfg.adversarial_gamma) == (5000, 100_000, 10.0)
    assert (cfg.image_size, cfg.patch_size, cfg.latent_dim) == (64, 4, 32)
    assert (cfg.lam_dim, cfg.lam_depth, cfg.lam_heads) == (512, 8, 8)
    assert (cfg.wm_dim, cfg.wm_depth, cfg.wm_heads) == (512, 12, 8)
    assert (cfg.beta_0, cfg.beta_1, cfg.max_action_tokens, cfg.num_sampling_steps) == (0.1, 20.0, 4, 50)
    assert cfg.adversarial and not cfg.push_to_hub and cfg.normalization_mapping["VISUAL"].value == "IDENTITY"
    opt, sched = cfg.get_optimizer_preset(), cfg.get_scheduler_preset()
    assert (opt.lr, opt.weight_decay, tuple(opt.betas)) == (3e-4, 0.03, (0.99, 0.99))
    assert sched.num_warmup_steps == 5000


def test_small_preset_fills_and_explicit_fields_win():
    small = ClawConfig(preset="small")
    assert small.wm_dim < 512 and small.optimizer_warmup_steps < 5000
    override = ClawConfig(preset="small", wm_depth=4, optimizer_warmup_steps=7)
    assert override.wm_depth == 4 and override.optimizer_warmup_steps == 7 and override.wm_dim == small.wm_dim
    with pytest.raises(ClawConfigError, match="preset='huge' is not a known preset"):
        ClawConfig(preset="huge")


def test_delta_indices_follow_tokens_and_stride():
    cfg = ClawConfig(**{**TINY, "num_action_tokens": 3, "frame_stride": 2})
    assert cfg.observation_delta_indices == [0, 2, 4, 6]
    assert cfg.drop_n_last_frames == 6
    assert cfg.action_delta_indices is None and cfg.reward_delta_indices is None


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"image_size": 18}, r"image_size=18 is not divisible by --policy.patch_size=4"),
        ({"num_action_tokens": 5}, r"num_action_tokens=5 must be between 1 and .*max_action_tokens=4"),
        ({"frame_stride": 0}, r"frame_stride=0"),
        ({"init_scheme": "kaiming"}, r"init_scheme='kaiming' is not one of mimetic, vit"),
        ({"lam_tokens": "joint"}, r"lam_tokens='joint' is not one of separate, fusion"),
        ({"lam_latent_norm": "bn"}, r"lam_latent_norm='bn' is not one of l2, batch_l2"),
        ({"wm_action_conditioning": "film"}, r"wm_action_conditioning='film' is not one of token, adaln"),
        ({"diffusion_target": "delta"}, r"diffusion_target='delta' is not one of frame, residual"),
        ({"residual_scale": 0.0}, r"residual_scale=0.0 must be > 0"),
        ({"prediction": "x0"}, r"prediction='x0' is not one of eps, v"),
        ({"loss_weighting": "snr"}, r"loss_weighting='snr' is not one of none, min_snr"),
        ({"adversarial_start_step": -1}, r"adversarial_start_step=-1 must be >= 0"),
    ],
)
def test_bad_numbers_fail_when_the_config_is_built(overrides, message):
    with pytest.raises(ClawConfigError, match=message):
        ClawConfig(**{**TINY, **overrides})


def test_option_names_match_the_model_code():
    from lerobot_claw.claw import LOSS_WEIGHTINGS, PREDICTIONS, TARGETS
    from lerobot_claw.lam import LAM_TOKENS, LATENT_NORMS
    from lerobot_claw.transformer import INIT_SCHEMES
    from lerobot_claw.uvit import ACTION_CONDITIONING
    from lerobot_policy_claw.claw import configuration_claw

    assert configuration_claw.INIT_SCHEMES == INIT_SCHEMES
    assert configuration_claw.LAM_TOKENS == LAM_TOKENS
    assert configuration_claw.LATENT_NORMS == LATENT_NORMS
    assert configuration_claw.ACTION_CONDITIONING == ACTION_CONDITIONING
    assert configuration_claw.DIFFUSION_TARGETS == TARGETS
    assert configuration_claw.PREDICTIONS == PREDICTIONS
    assert configuration_claw.LOSS_WEIGHTINGS == LOSS_WEIGHTINGS


def test_dataset_without_camera_fails_in_make_policy(tmp_path):
    import numpy as np

    features = {"observation.state": {"dtype": "float32", "shape": (2,), "names": ["x", "y"]}}
    ds = LeRobotDataset.create(
        repo_id="local/no_cam", fps=10, features=features, root=tmp_path / "no_cam", use_videos=False
    )
    for _ in range(2):
        for _ in range(8):
            ds.add_frame({"observation.state": np.zeros(2, dtype=np.float32), "task": "none"})
        ds.save_episode()
    ds.finalize()
    meta = LeRobotDatasetMetadata("local/no_cam", root=tmp_path / "no_cam")
    with pytest.raises(
        ValueError, match=r"needs at least one camera .* features are \['observation.state'\]"
    ):
        make_policy(ClawConfig(**TINY), ds_meta=meta)


def test_unknown_image_key_and_too_long_stride_fail_in_make_policy(block_world_dataset):
    repo_id, root = block_world_dataset
    meta = LeRobotDatasetMetadata(repo_id, root=root)
    with pytest.raises(
        ValueError, match=r"image_key=observation.images.wrist is not a camera .*observation.images.front"
    ):
        make_policy(ClawConfig(**TINY, image_key="observation.images.wrist"), ds_meta=meta)
    # 4 tokens x stride 8 needs 33 frames; the fixture's episodes have 24.
    with pytest.raises(
        ValueError,
        match=r"needs 33 frames .* longest episode has 24 frames. Fix: lower --policy.frame_stride to at most 5",
    ):
        make_policy(ClawConfig(**TINY, frame_stride=8), ds_meta=meta)
    policy = make_policy(ClawConfig(**TINY, frame_stride=5), ds_meta=meta)  # 21 frames fit
    assert policy.image_key == CAM


def test_real_batch_through_processor_and_forward(block_world_with_actions):
    """A dataset with state and actions: the delta indices give clips, the extra columns are ignored."""
    from lerobot.datasets.factory import resolve_delta_timestamps

    repo_id, root = block_world_with_actions
    meta = LeRobotDatasetMetadata(repo_id, root=root)
    cfg = ClawConfig(**TINY, frame_stride=2, diagnostics_freq=0)
    policy = make_policy(cfg, ds_meta=meta)
    assert set(cfg.output_features) == {"action"} and cfg.image_key == CAM
    dataset = LeRobotDataset(
        repo_id, root=root, delta_timestamps=resolve_delta_timestamps(cfg, meta), video_backend="pyav"
    )
    item = dataset[0]
    assert item[CAM].shape == (5, 3, 64, 64)
    # Frames 0, 2, 4, 6, 8 of episode 0 (frame_stride=2).
    assert torch.allclose(item[CAM][1], dataset[2][CAM][0], atol=1e-6)
    pre, _ = make_pre_post_processors(cfg, dataset_stats=meta.stats)
    batch = pre(torch.utils.data.default_collate([dataset[i] for i in (0, 5, 10)]))
    assert (
        batch[CAM].shape == (3, 5, 3, 16, 16)
        and 0.0 <= float(batch[CAM].min()) <= float(batch[CAM].max()) <= 1.0
    )
    loss, logs = policy.forward(batch)
    assert torch.isfinite(loss) and logs["valid_fraction"] == 1.0


def test_forward_logs_losses_delta_and_meters():
    policy = ClawPolicy(tiny_config(diagnostics_num_steps=2))
    loss, logs = policy.forward(clip_batch())
    assert loss.requires_grad and torch.isfinite(loss)
    loss.backward()
    assert all(p.grad is not None for p in policy.model.lam.parameters())
    for key in ("loss_cond", "loss_zonly", "delta", "valid_fraction", *SAMPLING_METERS, *LATENT_METERS):
        assert key in logs and isinstance(logs[key], float) and math.isfinite(logs[key]), key
    assert logs["delta"] == 0.0 and logs["valid_fraction"] == 1.0
    assert logs["delta_psnr"] == pytest.approx(logs["psnr_rollout"] - logs["psnr_random"])
    # Later steps without a measurement log the last one, so the keys never change between steps.
    policy.update()
    _, later = policy.forward(clip_batch(seed=1))
    assert later.keys() == logs.keys() and later["psnr_rollout"] == logs["psnr_rollout"]


def test_forward_drops_clips_with_padded_frames():
    policy = ClawPolicy(tiny_config(diagnostics_freq=0))
    batch = clip_batch()
    batch[f"{CAM}_is_pad"][0, -1] = True
    torch.manual_seed(3)
    masked, logs = policy.forward(batch)
    torch.manual_seed(3)
    only_valid, _ = policy.forward({CAM: batch[CAM][1:], f"{CAM}_is_pad": batch[f"{CAM}_is_pad"][1:]})
    assert logs["valid_fraction"] == 0.75
    assert torch.equal(masked, only_valid)
    batch[f"{CAM}_is_pad"][:] = True
    empty, logs = policy.forward(batch)
    assert float(empty.detach()) == 0.0 and logs["valid_fraction"] == 0.0
    empty.backward()


def test_forward_rejects_single_frames():
    policy = ClawPolicy(tiny_config())
    with pytest.raises(ValueError, match=r"needs clips of 5 frames"):
        policy.forward({CAM: torch.rand(2, 3, 64, 64)})


def test_step_counter_drives_delta_and_no_adv_ablation():
    policy = ClawPolicy(tiny_config(adversarial_steps=10, diagnostics_freq=0))
    for _ in range(5):
        policy.update()
    assert int(policy.train_step) == 5
    _, logs = policy.forward(clip_batch())
    assert logs["delta"] == pytest.approx(adversarial_weight(5, 10, 10.0)) and logs["delta"] > 0.9
    ablation = ClawPolicy(tiny_config(adversarial=False, diagnostics_freq=0))
    ablation.update()
    assert ablation.forward(clip_batch())[1]["delta"] == 0.0
    assert "train_step" in policy.state_dict()


def test_select_action_points_to_claw_act():
    policy = ClawPolicy(tiny_config())
    with pytest.raises(NotImplementedError, match="claw_act"):
        policy.select_action({CAM: torch.rand(1, 3, 64, 64)})
    with pytest.raises(NotImplementedError, match="claw_act"):
        policy.predict_action_chunk({CAM: torch.rand(1, 3, 64, 64)})


def test_encode_and_rollout_shapes_norm_range_and_determinism():
    policy = ClawPolicy(tiny_config()).eval()
    frames = torch.rand(2, 6, 3, 40, 40)  # any resolution, any T
    z = policy.encode_latent_actions(frames)
    assert z.shape == (2, 5, 32)
    assert torch.allclose(z.norm(dim=-1), torch.ones(2, 5), atol=1e-5)
    # 6 latents > max_action_tokens (4): two autoregressive chunks.
    out = policy.rollout(
        frames[:, 0], torch.cat([z, z[:, :1]], dim=1), num_steps=3, generator=torch.Generator().manual_seed(0)
    )
    assert out.shape == (2, 6, 3, 16, 16)
    assert out.min() >= 0.0 and out.max() <= 1.0
    again = policy.rollout(
        frames[:, 0], torch.cat([z, z[:, :1]], dim=1), num_steps=3, generator=torch.Generator().manual_seed(0)
    )
    assert torch.equal(out, again)
    with pytest.raises(ValueError, match="rollout takes"):
        policy.rollout(frames, z)


def _assert_same_policy(a: ClawPolicy, b: ClawPolicy) -> None:
    sa, sb = a.state_dict(), b.state_dict()
    assert sa.keys() == sb.keys()
    for key in sa:
        assert torch.equal(sa[key], sb[key]), key
    frames = torch.rand(2, 5, 3, 64, 64, generator=torch.Generator().manual_seed(1))
    assert torch.equal(a.encode_latent_actions(frames), b.encode_latent_actions(frames))
    z = a.encode_latent_actions(frames)
    ra = a.rollout(frames[:, 0], z, num_steps=2, generator=torch.Generator().manual_seed(0))
    rb = b.rollout(frames[:, 0], z, num_steps=2, generator=torch.Generator().manual_seed(0))
    assert torch.equal(ra, rb)
    torch.manual_seed(0)
    la, _ = a.forward(clip_batch())
    torch.manual_seed(0)
    lb, _ = b.forward(clip_batch())
    assert torch.equal(la, lb)


def test_save_and_from_pretrained_folder_and_offline_hub_cache(tmp_path):
    policy = ClawPolicy(tiny_config(diagnostics_freq=0))
    for _ in range(3):
        policy.update()
    policy.eval()
    folder = tmp_path / "ckpt"
    policy.save_pretrained(folder)
    assert (folder / "model.safetensors").is_file() and not list(folder.glob("*.bin"))
    loaded = ClawPolicy.from_pretrained(folder)
    assert int(loaded.train_step) == 3 and loaded.config.image_key == CAM
    _assert_same_policy(policy, loaded)

    # The same files as a Hub snapshot in an HF cache: models--<org>--<name>/snapshots/<rev> + refs/main.
    cache = tmp_path / "hub"
    rev = "0123456789abcdef0123456789abcdef01234567"
    repo = cache / "models--claw-test--tiny"
    shutil.copytree(folder, repo / "snapshots" / rev)
    (repo / "refs").mkdir()
    (repo / "refs" / "main").write_text(rev)
    cfg = PreTrainedConfig.from_pretrained("claw-test/tiny", cache_dir=cache, local_files_only=True)
    from_hub = ClawPolicy.from_pretrained(
        "claw-test/tiny", config=cfg, cache_dir=cache, local_files_only=True
    )
    _assert_same_policy(policy, from_hub)


def test_resize_step_clips_frames_and_features():
    step = ClawResizeImagesProcessorStep(image_size=16, keys=[CAM])
    obs = step.observation({CAM: torch.rand(2, 5, 3, 48, 64), "observation.state": torch.zeros(2, 2)})
    assert obs[CAM].shape == (2, 5, 3, 16, 16) and obs["observation.state"].shape == (2, 2)
    assert resize_frames(torch.full((3, 32, 32), 255, dtype=torch.uint8), 8).shape == (3, 8, 8)
    assert torch.allclose(
        resize_frames(torch.full((1, 3, 32, 32), 255, dtype=torch.uint8), 8), torch.ones(1, 3, 8, 8)
    )
    same = torch.rand(1, 3, 16, 16)
    assert resize_frames(same, 16) is same
    feats = step.transform_features(
        {PipelineFeatureType.OBSERVATION: {CAM: PolicyFeature(FeatureType.VISUAL, (3, 64, 64))}}
    )
    assert feats[PipelineFeatureType.OBSERVATION][CAM].shape == (3, 16, 16)
    assert ClawResizeImagesProcessorStep(**step.get_config()) == step


def test_policy_sampler_flag_reaches_the_sampler(tmp_path, monkeypatch):
    """`--policy.sampler` on a saved checkpoint (what claw-diagnose parses; lerobot-train likewise) picks the solver."""
    import draccus

    from lerobot_claw import SAMPLERS
    from lerobot_claw import claw as claw_module
    from lerobot_policy_claw.claw import configuration_claw

    cfg = tiny_config()
    assert cfg.sampler == "euler" and configuration_claw.SAMPLERS == SAMPLERS
    ClawPolicy(cfg).save_pretrained(tmp_path)
    loaded = PreTrainedConfig.from_pretrained(tmp_path, cli_overrides=["--sampler=dpmpp_2m", "--num_sampling_steps=3"])
    policy = ClawPolicy.from_pretrained(tmp_path, config=loaded)
    seen, real = [], claw_module.sample
    monkeypatch.setattr(claw_module, "sample", lambda *a, **k: seen.append((a[3], k["num_steps"])) or real(*a, **k))
    policy.rollout(torch.rand(1, 3, 16, 16), torch.nn.functional.normalize(torch.randn(1, 2, 32), dim=-1))
    assert seen == [("dpmpp_2m", 3)]
    policy.rollout(torch.rand(1, 3, 16, 16), torch.randn(1, 1, 32), sampler="heun", num_steps=2)
    assert seen[-1] == ("heun", 2)
    with pytest.raises(ClawConfigError, match="--policy.sampler='rk45' is not one of euler, ddim, heun, dpmpp_2m"):
        draccus.parse(ClawConfig, args=["--preset=small", "--sampler=rk45"])
