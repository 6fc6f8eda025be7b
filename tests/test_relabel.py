"""claw-relabel: latent actions from a tiny `claw` checkpoint written as a derived LeRobotDataset."""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import lerobot_policy_claw  # noqa: F401
import numpy as np
import pandas as pd
import pytest
import torch
from claw_dataset_tools.relabel_lib import (
    METADATA_FILE,
    RelabelError,
    make_windows,
    relabel_dataset,
    shard_episodes,
    target_indices,
)
from conftest import cli, run_cli
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from tiny_policies import TINY_ACT_FLAGS, TINY_ACT_KW, TINY_CLAW_KW

CAMERA = "observation.images.front"
STRIDE = 2


def save_tiny_claw(path: Path, stride: int = STRIDE) -> Path:
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot_policy_claw.configuration_claw import ClawConfig
    from lerobot_policy_claw.modeling_claw import ClawPolicy

    torch.manual_seed(0)
    cfg = ClawConfig(
        **TINY_CLAW_KW,
        device="cpu",
        frame_stride=stride,
        input_features={CAMERA: PolicyFeature(FeatureType.VISUAL, (3, 64, 64))},
    )
    policy = ClawPolicy(cfg)
    # The default (mimetic) init already gives an untrained LAM frame-dependent latents (mean
    # pairwise cosine 0.98 on block-world pairs, vs 0.9995 with the ViT init), so pairing mistakes
    # show up in the comparisons below.
    policy.save_pretrained(path)
    return path


def parquet_column(root: Path, key: str) -> np.ndarray:
    files = sorted((root / "data").glob("*/*.parquet"))
    return np.stack(pd.concat([pd.read_parquet(f) for f in files])[key].to_numpy())


def relabel_cli(dataset, ckpt: Path, out: Path, *extra: str):
    repo_id, root = dataset
    return run_cli(
        [
            "claw-relabel",
            f"--dataset.repo_id={repo_id}",
            f"--dataset.root={root}",
            f"--policy.path={ckpt}",
            "--output_repo_id=local/relabelled",
            f"--output_root={out}",
            "--device=cpu",
            "--num_workers=0",
            "--batch_size=16",
            "--window=10",
            *extra,
        ],
        timeout=300,
    )


@pytest.fixture(scope="module")
def claw_ckpt(tmp_path_factory):
    return save_tiny_claw(tmp_path_factory.mktemp("relabel") / "claw_ckpt")


@pytest.fixture(scope="module")
def relabelled(block_world_with_actions, claw_ckpt, tmp_path_factory):
    out = tmp_path_factory.mktemp("relabel") / "with_actions_latents"
    proc = relabel_cli(block_world_with_actions, claw_ckpt, out)
    return out, proc


def expected_latents(dataset, ckpt: Path) -> np.ndarray:
    """z_t = LAM(o_t, o_min(t+s, L-1)) per episode, frames read one by one through LeRobotDataset."""
    from lerobot_policy_claw.modeling_claw import ClawPolicy

    policy = ClawPolicy.from_pretrained(ckpt)
    ds = LeRobotDataset(dataset[0], root=dataset[1], video_backend="pyav")
    out = []
    for ep in range(ds.meta.total_episodes):
        start, stop = (
            int(ds.meta.episodes[ep]["dataset_from_index"]),
            int(ds.meta.episodes[ep]["dataset_to_index"]),
        )
        frames = torch.stack([ds[i][CAMERA] for i in range(start, stop)])  # (L, 3, H, W)
        tgt = target_indices(stop - start, STRIDE)
        pairs = torch.stack([frames, frames[torch.as_tensor(tgt)]], dim=1)  # (L, 2, 3, H, W)
        out.append(policy.encode_latent_actions(pairs)[:, 0].numpy())
    return np.concatenate(out)


def test_output_shapes_norms_stats_metadata(relabelled, block_world_with_actions, claw_ckpt):
    out, _ = relabelled
    ds = LeRobotDataset("local/relabelled", root=out, video_backend="pyav")
    assert ds.meta.features["action"]["shape"] in ([32], (32,))
    assert ds.meta.features["original_action"]["shape"] in ([2], (2,))
    assert "observation.state" in ds.meta.features and CAMERA in ds.meta.video_keys
    assert ds.num_frames == 96 and ds.num_episodes == 4
    item = ds[7]
    assert item["action"].shape == (32,) and item[CAMERA].shape == (3, 64, 64)

    latents = parquet_column(out, "action")
    np.testing.assert_allclose(np.linalg.norm(latents, axis=1), 1.0, atol=1e-5)
    np.testing.assert_array_equal(
        parquet_column(out, "original_action"), parquet_column(block_world_with_actions[1], "action")
    )

    stats = json.loads((out / "meta" / "stats.json").read_text())
    np.testing.assert_allclose(stats["action"]["mean"], latents.mean(0), atol=1e-5)
    np.testing.assert_allclose(stats["action"]["std"], latents.std(0), atol=1e-5)
    assert len(stats["original_action"]["mean"]) == 2

    record = json.loads((out / METADATA_FILE).read_text())
    assert (
        record["lam"]["sha256"] == hashlib.sha256((claw_ckpt / "model.safetensors").read_bytes()).hexdigest()
    )
    assert record["lam"]["config"] == json.loads((claw_ckpt / "config.json").read_text())
    assert record["lam"]["path"] == str(claw_ckpt.resolve()) and record["lam"]["source"] == "local"
    assert record["frame_stride"] == STRIDE and record["camera_key"] == CAMERA
    assert (
        record["episode_end"] == "clamp_to_last_frame" and record["original_action_key"] == "original_action"
    )
    assert not out.with_name(out.name + ".claw_relabel_work").exists()  # side files removed after success


def test_latents_pair_frames_within_episodes(relabelled, block_world_with_actions, claw_ckpt):
    from lerobot_policy_claw.modeling_claw import ClawPolicy

    latents = parquet_column(relabelled[0], "action")
    expected = expected_latents(block_world_with_actions, claw_ckpt)
    np.testing.assert_allclose(latents, expected, atol=2e-5)
    assert list(target_indices(5, 2)) == [2, 3, 4, 4, 4]
    # The episode-boundary rule: the last STRIDE frames t of an episode pair with its own last frame,
    # LAM(o_t, o_{L-1}), never with the frame t + STRIDE of the next episode. Both pairings are
    # computed here; they differ by far more than the tolerance, so a crossing pair would fail.
    policy = ClawPolicy.from_pretrained(claw_ckpt)
    ds = LeRobotDataset(block_world_with_actions[0], root=block_world_with_actions[1], video_backend="pyav")
    ends = [int(ds.meta.episodes[ep]["dataset_to_index"]) for ep in range(ds.meta.total_episodes)]
    for end in ends[:-1]:  # every episode that has a next one
        tail = range(end - STRIDE, end)
        frame = {i: ds[i][CAMERA] for i in [*tail, end - 1, *(t + STRIDE for t in tail)]}
        within = torch.stack([torch.stack([frame[t], frame[end - 1]]) for t in tail])
        across = torch.stack([torch.stack([frame[t], frame[t + STRIDE]]) for t in tail])
        with torch.no_grad():
            z_within = policy.encode_latent_actions(within)[:, 0].numpy()
            z_across = policy.encode_latent_actions(across)[:, 0].numpy()
        gap = np.abs(z_within - z_across).max(axis=1)  # per frame
        assert gap.min() > 100 * 2e-5, f"the two pairings must be distinguishable, got {gap}"
        np.testing.assert_allclose(latents[list(tail)], z_within, atol=2e-5)
        for got, crossing in zip(latents[list(tail)], z_across, strict=True):
            assert not np.allclose(got, crossing, atol=2e-5)


def test_sharding_covers_every_episode_once():
    episodes = list(range(11))
    for world in (1, 2, 3, 4):
        shards = [shard_episodes(episodes, r, world) for r in range(world)]
        assert sorted(e for s in shards for e in s) == episodes
        assert max(map(len, shards)) - min(map(len, shards)) <= 1
    windows = make_windows({0: 24, 1: 5}, [0, 1], window=10)
    assert [(w.episode, w.start, w.stop) for w in windows] == [
        (0, 0, 10),
        (0, 10, 20),
        (0, 20, 24),
        (1, 0, 5),
    ]
    with pytest.raises(ValueError):
        shard_episodes(episodes, 2, 2)


class Interrupted(RuntimeError):
    pass


def test_resume_after_interruption_gives_the_same_result(block_world_dataset, claw_ckpt, tmp_path):
    repo_id, root = block_world_dataset
    kwargs = dict(
        repo_id=repo_id,
        root=root,
        policy_path=str(claw_ckpt),
        output_repo_id="local/resumed",
        device="cpu",
        num_workers=0,
        batch_size=8,
        window=10,
        save_every=8,
        progress=False,
    )
    clean = relabel_dataset(output_root=tmp_path / "clean", **kwargs)

    def stop_after_two(_: int, calls=[]) -> None:  # noqa: B006  (call counter)
        calls.append(1)
        if len(calls) == 2:
            raise Interrupted

    out = tmp_path / "resumed"
    with pytest.raises(Interrupted):
        relabel_dataset(output_root=out, on_flush=stop_after_two, **kwargs)
    work = tmp_path / "resumed.claw_relabel_work"
    saved = sorted((work / "latents").glob("rank*.npz"))
    assert len(saved) == 2 and not out.exists()
    (work / "latents" / ".rank0-killed.tmp.npz").write_bytes(b"half a file")  # a kill mid-write

    computed = []
    relabel_dataset(output_root=out, on_flush=computed.append, **kwargs)
    assert 0 < computed[-1] < 96  # only the rest was computed
    np.testing.assert_allclose(parquet_column(out, "action"), parquet_column(clean, "action"), atol=1e-6)
    assert (
        "original_action" not in LeRobotDataset("local/resumed", root=out).meta.features
    )  # action-free input

    with pytest.raises(RelabelError, match="already exists"):
        relabel_dataset(output_root=out, **kwargs)


def test_two_processes_match_one(relabelled, block_world_with_actions, claw_ckpt, tmp_path):
    repo_id, root = block_world_with_actions
    out = tmp_path / "two_ranks"
    run_cli(
        [
            "torchrun",
            "--standalone",
            "--nproc_per_node",
            "2",
            cli("claw-relabel"),
            f"--dataset.repo_id={repo_id}",
            f"--dataset.root={root}",
            f"--policy.path={claw_ckpt}",
            "--output_repo_id=local/two_ranks",
            f"--output_root={out}",
            "--device=cpu",
            "--num_workers=0",
            "--batch_size=16",
            "--window=10",
        ],
        timeout=300,
    )
    np.testing.assert_allclose(
        parquet_column(out, "action"), parquet_column(relabelled[0], "action"), atol=1e-6
    )
    assert json.loads((out / METADATA_FILE).read_text())["world_size"] == 2


def test_bad_inputs_fail_clearly(block_world_with_actions, claw_ckpt, tmp_path):
    repo_id, root = block_world_with_actions
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot_policy_claw.configuration_claw_act import ClawActConfig
    from lerobot_policy_claw.modeling_claw_act import ClawActPolicy

    act_dir = tmp_path / "claw_act_ckpt"
    ClawActPolicy(
        ClawActConfig(
            input_features={CAMERA: PolicyFeature(FeatureType.VISUAL, (3, 64, 64))},
            output_features={"action": PolicyFeature(FeatureType.ACTION, (32,))},
            **TINY_ACT_KW,
            device="cpu",
        )
    ).save_pretrained(act_dir)
    # Through the console script: exit status 2 and the message on stderr.
    base = [
        "claw-relabel",
        f"--dataset.repo_id={repo_id}",
        f"--dataset.root={root}",
        "--output_repo_id=local/x",
        "--device=cpu",
        "--num_workers=0",
    ]
    cli_cases = [
        (
            [f"--policy.path={act_dir}", f"--output_root={tmp_path / 'a'}"],
            r"is a 'claw_act' checkpoint; claw-relabel needs a `claw`",
        ),
        ([f"--policy.path={claw_ckpt}"], r"--output_root is required"),
    ]
    for args, message in cli_cases:
        proc = run_cli([*base, *args], check=False, timeout=120)
        assert proc.returncode == 2, (args, proc.stderr[-2000:])
        assert re.search(message, proc.stderr), (message, proc.stderr[-2000:])

    # The same checks in the library (what the CLI calls), without a process start each.
    common = {
        "repo_id": repo_id,
        "root": root,
        "output_repo_id": "local/x",
        "device": "cpu",
        "progress": False,
    }
    lib_cases = [
        (
            {"policy_path": str(tmp_path / "nowhere"), "output_root": tmp_path / "b"},
            "neither a local folder nor a Hub model",
        ),
        (
            {
                "policy_path": str(claw_ckpt),
                "output_root": tmp_path / "c",
                "camera_key": "observation.images.wrist",
            },
            r"'observation.images.wrist'.*not in --dataset.root",
        ),
        ({"policy_path": str(claw_ckpt), "output_root": root}, r"--output_root=.* already exists"),
        (
            {"policy_path": str(claw_ckpt), "output_root": tmp_path / "d", "dtype": "fp16"},
            "--dtype=fp16: choose auto",
        ),
        (
            {"policy_path": str(claw_ckpt), "output_root": tmp_path / "e", "root": tmp_path / "no_dataset"},
            r"--dataset.root=.*no_dataset has no meta/info.json",
        ),
    ]
    for kwargs, message in lib_cases:
        with pytest.raises(RelabelError, match=message):
            relabel_dataset(**{**common, **kwargs})


def test_relabelled_dataset_trains_claw_act(relabelled, tmp_path):
    out, _ = relabelled
    proc = run_cli(
        [
            "lerobot-train",
            "--dataset.repo_id=local/relabelled",
            f"--dataset.root={out}",
            "--dataset.video_backend=pyav",
            "--policy.type=claw_act",
            "--policy.device=cpu",
            *TINY_ACT_FLAGS,
            "--wandb.enable=false",
            "--num_workers=0",
            "--steps=12",
            "--batch_size=8",
            "--log_freq=2",
            "--save_freq=12",
            f"--output_dir={tmp_path / 'train'}",
        ],
        timeout=600,
    )
    l1 = [float(x) for x in re.findall(r"l1_loss:([0-9.]+)", proc.stdout + proc.stderr)]
    assert len(l1) >= 5 and np.mean(l1[-2:]) < np.mean(l1[:2]), l1
    config = json.loads((tmp_path / "train/checkpoints/last/pretrained_model/config.json").read_text())
    assert config["output_features"]["action"]["shape"] == [32] and config["stage"] == "pretrain"


def test_image_datasets_are_read_through_lerobot(claw_ckpt, tmp_path):
    """Cameras stored as images (not video) go through LeRobotDataset.__getitem__."""
    from claw_dataset_tools.synthetic import render_block_world

    root = tmp_path / "image_world"
    features = {CAMERA: {"dtype": "image", "shape": (64, 64, 3), "names": ["height", "width", "channels"]}}
    ds = LeRobotDataset.create(
        repo_id="local/image_world", fps=10, features=features, root=root, use_videos=False
    )
    rng = np.random.default_rng(0)
    for length in (6, 3):
        episode = render_block_world(rng, length, 64)
        for t in range(length):
            ds.add_frame({CAMERA: episode.frames[t], "task": "play"})
        ds.save_episode()
    ds.finalize()
    out = relabel_dataset(
        "local/image_world",
        root,
        str(claw_ckpt),
        "local/image_latents",
        tmp_path / "out",
        device="cpu",
        num_workers=0,
        batch_size=4,
        progress=False,
    )
    np.testing.assert_allclose(
        parquet_column(out, "action"), expected_latents(("local/image_world", root), claw_ckpt), atol=2e-5
    )

    # bf16 autocast (what --dtype=auto picks on a bf16 GPU; forced here on the CPU): still unit norm,
    # and close to the fp32 latents.
    bf16 = relabel_dataset(
        "local/image_world",
        root,
        str(claw_ckpt),
        "local/image_latents_bf16",
        tmp_path / "out_bf16",
        device="cpu",
        dtype="bf16",
        num_workers=0,
        batch_size=4,
        progress=False,
    )
    z16, z32 = parquet_column(bf16, "action"), parquet_column(out, "action")
    np.testing.assert_allclose(np.linalg.norm(z16, axis=1), 1.0, atol=1e-5)
    assert (z16 * z32).sum(axis=1).min() > 0.99
    assert json.loads((bf16 / METADATA_FILE).read_text())["autocast"] == "bf16"
