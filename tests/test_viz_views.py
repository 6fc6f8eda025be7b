"""claw-viz: each Rerun view on tiny fixtures, checked by reading the `.rrd` back.

A tiny `claw` checkpoint is trained through `lerobot-train` on the generated block world, the world
is relabelled through `claw-relabel`, and one `claw-viz` run writes the four dataset/world-model
views; the tests recompute what the views show (latents, PSNR, ℓ2 neighbours) independently.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from conftest import run_cli
from tiny_policies import TINY_CLAW_FLAGS

from claw_pipeline.common.rrd import blueprint_count, images, read_rrd, scalars

TINY_CLAW = ["--policy.type=claw", *TINY_CLAW_FLAGS, "--policy.num_sampling_steps=2", "--policy.diagnostics_freq=0"]
COMMON = ["--num_workers=0", "--policy.device=cpu", "--wandb.enable=false", "--policy.push_to_hub=false"]
HORIZON, TOP_K = 3, 3


@pytest.fixture(scope="module")
def claw_ckpt(block_world_dataset, tmp_path_factory):
    repo_id, root = block_world_dataset
    out = tmp_path_factory.mktemp("viz") / "claw"
    run_cli(["lerobot-train", *TINY_CLAW, f"--dataset.repo_id={repo_id}", f"--dataset.root={root}",
             f"--output_dir={out}", "--steps=2", "--batch_size=2", "--save_freq=2", "--log_freq=1", *COMMON])
    ckpt = out / "checkpoints" / "last" / "pretrained_model"
    # Two steps leave the world model's zero-initialised output layer at ~1e-5, so its ε̂ ≈ 0 and a
    # rollout is the sampler's noise whatever the first frame: random output weights make the frames
    # depend on o_0, so the views' tests can tell a rollout from the wrong frame.
    from safetensors.torch import load_file, save_file

    weights = load_file(ckpt / "model.safetensors")
    head = weights["model.world_model.decoder_pred.weight"]
    weights["model.world_model.decoder_pred.weight"] = 0.5 * torch.randn(
        head.shape, generator=torch.Generator().manual_seed(0)
    )
    save_file(weights, str(ckpt / "model.safetensors"))
    return ckpt


@pytest.fixture(scope="module")
def latent_dataset(block_world_dataset, claw_ckpt, tmp_path_factory):
    repo_id, root = block_world_dataset
    out = tmp_path_factory.mktemp("viz") / "latent"
    run_cli(["claw-relabel", f"--dataset.repo_id={repo_id}", f"--dataset.root={root}", f"--policy.path={claw_ckpt}",
             "--output_repo_id=local/block_world_latent", f"--output_root={out}"])
    return "local/block_world_latent", out


@pytest.fixture(scope="module")
def recording(latent_dataset, claw_ckpt, tmp_path_factory):
    repo_id, root = latent_dataset
    rrd = tmp_path_factory.mktemp("viz") / "views.rrd"
    proc = run_cli(["claw-viz", "--view=episode,imagination,transfer,retrieval", f"--dataset.repo_id={repo_id}",
                    f"--dataset.root={root}", f"--claw_path={claw_ckpt}", "--episode=0", "--target_episode=2",
                    f"--horizon={HORIZON}", "--num_sampling_steps=2", f"--top_k={TOP_K}", "--num_queries=2",
                    f"--output={rrd}"])
    assert "wrote" in proc.stdout and rrd.is_file()
    return rrd, read_rrd(rrd)


def _dataset(repo_id, root):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(repo_id, root=root, video_backend="pyav")


def _frames_u8(ds, indices) -> list[np.ndarray]:
    return [(ds[int(i)]["observation.images.front"].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)
            for i in indices]


def test_recording_has_every_view_and_a_blueprint(recording):
    rrd, rec = recording
    for entity in ("/episode/camera", "/episode/latent", "/imagination/ground_truth", "/imagination/rollout",
                   "/imagination/psnr", "/transfer/source", "/transfer/transferred", "/transfer/target",
                   "/retrieval/query/before", "/retrieval/query/after", f"/retrieval/neighbour_{TOP_K - 1}/after"):
        assert entity in rec, f"{entity} missing from {sorted(rec)}"
    assert blueprint_count(rrd) == 1
    assert "frame_index" in rec["/episode/camera"].rows and "step" in rec["/imagination/psnr"].rows
    assert "query" in rec["/retrieval/query/before"].rows


def test_episode_view_shows_the_frames_and_the_relabelled_latents(recording, latent_dataset):
    _, rec = recording
    ds = _dataset(*latent_dataset)
    start, stop = ds.meta.episodes["dataset_from_index"][0], ds.meta.episodes["dataset_to_index"][0]
    logged = images(rec["/episode/camera"])
    assert len(logged) == stop - start
    for got, want in zip(logged[:3], _frames_u8(ds, range(start, start + 3)), strict=True):
        np.testing.assert_array_equal(got, want)
    z = np.asarray(ds.hf_dataset.with_format("numpy")[start:stop]["action"], dtype=np.float64)
    np.testing.assert_allclose(scalars(rec["/episode/latent"]), z, rtol=0, atol=1e-6)
    assert rec["/episode/latent"].static["SeriesLines:names"][:2] == ["z0", "z1"]


def _claw(claw_ckpt):
    import lerobot_policy_claw  # noqa: F401
    from lerobot_policy_claw.claw.modeling_claw import ClawPolicy

    return ClawPolicy.from_pretrained(claw_ckpt).eval()


def _episode_frames(ds, ep: int, stride: int = 1) -> torch.Tensor:
    """Frames 0, stride, ..., HORIZON * stride of episode `ep`, (HORIZON + 1, 3, H, W) float in [0, 1]."""
    start = ds.meta.episodes["dataset_from_index"][ep]
    return torch.stack([ds[start + k * stride]["observation.images.front"] for k in range(HORIZON + 1)])


def _u8(frames: torch.Tensor) -> np.ndarray:
    """(N, 3, H, W) float in [0, 1] → (N, H, W, 3) uint8."""
    return (frames.clamp(0, 1) * 255).round().to(torch.uint8).permute(0, 2, 3, 1).numpy()


def _expected_rollout(policy, first: torch.Tensor, z: torch.Tensor) -> np.ndarray:
    """`rollout(first, z)` as claw-viz runs it (--num_sampling_steps=2, --seed=0), as 8-bit HWC frames."""
    from claw_pipeline.common.views import resize_frames

    first = resize_frames(first[None], policy.config.image_size)  # the model's resolution
    with torch.no_grad():
        out = policy.rollout(first, z[None], num_steps=2, generator=torch.Generator().manual_seed(0))[0]
    return _u8(out)


def test_imagination_rolls_out_the_inferred_latents_from_the_first_frame(recording, latent_dataset, claw_ckpt):
    _, rec = recording
    gt, rollout = images(rec["/imagination/ground_truth"]), images(rec["/imagination/rollout"])
    assert len(gt) == len(rollout) == HORIZON + 1
    np.testing.assert_array_equal(gt[0], rollout[0])  # the rollout starts from the real first frame
    policy = _claw(claw_ckpt)
    frames = _episode_frames(_dataset(*latent_dataset), 0, int(policy.config.frame_stride or 1))
    from claw_pipeline.common.views import resize_frames

    np.testing.assert_array_equal(np.stack(gt), _u8(resize_frames(frames, policy.config.image_size)))
    with torch.no_grad():
        z = policy.encode_latent_actions(frames[None])[0]
    # Frames 1..H are rollout(o_0, z) with the latents inferred from the ground truth, bit for bit.
    expected = _expected_rollout(policy, frames[0], z)
    np.testing.assert_array_equal(np.stack(rollout[1:]), expected)
    # ... which a rollout from another frame does not give (the comparison can tell them apart).
    assert not np.array_equal(_expected_rollout(policy, frames[1], z), expected)
    mse = [np.mean((p.astype(np.float64) - g.astype(np.float64)) ** 2) for p, g in zip(rollout[1:], gt[1:], strict=True)]
    expected_psnr = [10 * np.log10(255.0**2 / m) for m in mse]
    np.testing.assert_allclose(scalars(rec["/imagination/psnr"]).ravel(), expected_psnr, rtol=1e-9)


def test_transfer_applies_the_source_latents_to_the_target_first_frame(recording, latent_dataset, claw_ckpt):
    _, rec = recording
    source, target, moved = (images(rec[f"/transfer/{k}"]) for k in ("source", "target", "transferred"))
    assert len(source) == len(moved) == HORIZON + 1
    np.testing.assert_array_equal(moved[0], target[0])
    assert not np.array_equal(source[0], target[0])  # two different episodes
    ds, policy = _dataset(*latent_dataset), _claw(claw_ckpt)
    stride = int(policy.config.frame_stride or 1)
    src, tgt = _episode_frames(ds, 0, stride), _episode_frames(ds, 2, stride)
    from claw_pipeline.common.views import resize_frames

    np.testing.assert_array_equal(np.stack(target), _u8(resize_frames(tgt, policy.config.image_size)))
    with torch.no_grad():
        z = policy.encode_latent_actions(src[None])[0]
    np.testing.assert_allclose(scalars(rec["/transfer/latent"]), z.numpy(), atol=1e-5)
    # Frames 1..H are rollout(target[0], z_source), bit for bit; not the rollout from the source frame.
    expected = _expected_rollout(policy, tgt[0], z)
    np.testing.assert_array_equal(np.stack(moved[1:]), expected)
    assert not np.array_equal(_expected_rollout(policy, src[0], z), expected)


def test_retrieval_neighbours_are_the_l2_nearest_latents(recording, latent_dataset):
    _, rec = recording
    ds = _dataset(*latent_dataset)
    stride = json.loads((latent_dataset[1] / "meta" / "claw_relabel.json").read_text())["frame_stride"]
    z = np.asarray(ds.hf_dataset.with_format("numpy")["action"], dtype=np.float64)
    starts, stops = ds.meta.episodes["dataset_from_index"], ds.meta.episodes["dataset_to_index"]
    # Query 0 is episode 0, frame 0; candidates are the transitions of the other episodes.
    candidates = [i for ep in range(1, len(starts)) for i in range(starts[ep], stops[ep] - stride)]
    dist = np.sort(np.linalg.norm(z[candidates] - z[starts[0]], axis=1))[:TOP_K]
    logged = [scalars(rec[f"/retrieval/neighbour_{k}/distance"])[0, 0] for k in range(TOP_K)]
    np.testing.assert_allclose(logged, dist, atol=1e-5)
    assert logged == sorted(logged)
    np.testing.assert_array_equal(images(rec["/retrieval/query/before"])[0], _frames_u8(ds, [starts[0]])[0])
    np.testing.assert_array_equal(images(rec["/retrieval/query/after"])[0], _frames_u8(ds, [starts[0] + stride])[0])
    assert len(images(rec["/retrieval/query/before"])) == 2  # --num_queries=2


def test_bad_input_names_the_flag(latent_dataset, tmp_path):
    repo_id, root = latent_dataset
    data = [f"--dataset.repo_id={repo_id}", f"--dataset.root={root}", f"--output={tmp_path / 'x.rrd'}"]
    proc = run_cli(["claw-viz", "--view=imagination", *data], check=False)
    assert proc.returncode != 0 and "--claw_path" in proc.stderr
    proc = run_cli(["claw-viz", "--view=nope", *data], check=False)
    assert proc.returncode != 0 and "unknown view" in proc.stderr
    proc = run_cli(["claw-viz", "--view=episode", "--episode=99", *data], check=False)
    assert proc.returncode != 0 and "--episode=99" in proc.stderr
    proc = run_cli(["claw-viz", "--view=episode", f"--dataset.repo_id={repo_id}", f"--dataset.root={tmp_path}"],
                   check=False)
    assert proc.returncode != 0 and "not a LeRobotDataset" in proc.stderr
    assert not (tmp_path / "x.rrd").exists()


@pytest.mark.slow
def test_policy_view_logs_a_simulator_rollout_with_its_actions(tmp_path):
    demos = tmp_path / "demos"
    run_cli(["claw-sim-record", "--task=push_duck", "--episodes=1", "--max_steps=12", "--keep_failed=true",
             "--repo_id=local/viz_demos", f"--root={demos}"])
    run = tmp_path / "act"
    run_cli(["lerobot-train", "--policy.type=claw_act", "--policy.stage=scratch", "--policy.dim_model=32",
             "--policy.dim_feedforward=64", "--policy.n_heads=2", "--policy.n_encoder_layers=1",
             "--policy.n_decoder_layers=1", "--policy.n_vae_encoder_layers=1", "--policy.chunk_size=4",
             "--policy.n_action_steps=4", "--policy.pretrained_backbone_weights=null",
             "--dataset.repo_id=local/viz_demos", f"--dataset.root={demos}", f"--output_dir={run}",
             "--steps=1", "--batch_size=2", "--save_freq=1", *COMMON])
    rrd, steps = tmp_path / "policy.rrd", 6
    run_cli(["claw-viz", "--view=policy", f"--policy_path={run / 'checkpoints/last/pretrained_model'}",
             "--task=push_duck", f"--max_steps={steps}", f"--output={rrd}"])
    rec = read_rrd(rrd)
    frames, actions = images(rec["/policy/camera"]), scalars(rec["/policy/action"])
    assert len(frames) == steps + 1 and frames[0].shape == (64, 64, 3)
    assert actions.shape == (steps, 4) and np.isfinite(actions).all()
    assert len(scalars(rec["/policy/reward"])) == steps
    assert not np.array_equal(frames[0], frames[-1])  # the arm moved
    assert "push_duck" in rec["/policy/info"].static["TextDocument:text"][0]
