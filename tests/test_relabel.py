"""claw-relabel: latent actions from a tiny `claw` checkpoint written as a derived LeRobotDataset."""

from __future__ import annotations

import hashlib
import json
import re
from collections import Counter
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
from conftest import cli, kill_when, run_cli
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from tiny_policies import TINY_ACT_FLAGS, TINY_ACT_KW, TINY_CLAW_KW

import lerobot_policy_claw  # noqa: F401
from claw_dataset_tools.relabel.job import relabel_dataset
from claw_dataset_tools.relabel.output import METADATA_FILE
from claw_dataset_tools.relabel.windows import RelabelError, make_windows, shard_episodes, target_indices

CAMERA = "observation.images.front"
STRIDE = 2


def save_tiny_claw(path: Path, stride: int = STRIDE) -> Path:
    from lerobot.configs.types import FeatureType, PolicyFeature

    from lerobot_policy_claw.claw.configuration_claw import ClawConfig
    from lerobot_policy_claw.claw.modeling_claw import ClawPolicy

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


def relabel_args(dataset, ckpt: Path, out: Path, *extra: str) -> list[str]:
    repo_id, root = dataset
    return [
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
    ]


def relabel_cli(dataset, ckpt: Path, out: Path, *extra: str):
    return run_cli(["claw-relabel", *relabel_args(dataset, ckpt, out, *extra)], timeout=300)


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
    from lerobot_policy_claw.claw.modeling_claw import ClawPolicy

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
    from lerobot_policy_claw.claw.modeling_claw import ClawPolicy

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

    from lerobot_policy_claw.claw_act.configuration_claw_act import ClawActConfig
    from lerobot_policy_claw.claw_act.modeling_claw_act import ClawActPolicy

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


# --- the promised error and resume paths (docs/reference/claw-relabel.md "Resume and several processes") ---


def side_file_windows(work: Path) -> list[tuple[str, int]]:
    """(window key, pairs) of every entry of every side file in `work`, duplicates included."""
    entries = []
    for file in sorted((work / "latents").glob("rank*.npz")):
        with np.load(file) as data:
            entries += [(key.replace("_", ":"), data[key].shape[0]) for key in data.files]
    return entries


def test_a_killed_rank_and_a_killed_write_then_one_process_completes_every_window_once(
    relabelled, block_world_with_actions, claw_ckpt, tmp_path
):
    out, work = tmp_path / "out", tmp_path / "out.claw_relabel_work"
    # 1) Two ranks; rank 1 gets a real SIGKILL right after its first side-file write. torchrun then
    #    stops rank 0 too: the run fails and writes no dataset.
    proc = run_cli(
        ["torchrun", "--standalone", "--nproc_per_node", "2", cli("claw-relabel"),
         *relabel_args(block_world_with_actions, claw_ckpt, out, "--save_every=8")],
        env={"CLAW_RELABEL_DEBUG_KILL": "after_flushes=1,rank=1"}, check=False, timeout=300,
    )  # fmt: skip
    assert proc.returncode != 0 and "SIGKILL" in proc.stdout + proc.stderr, proc.stderr[-3000:]
    assert not out.exists()
    by_rank = Counter(f.name.split("-")[0] for f in (work / "latents").glob("rank*.npz"))
    assert by_rank["rank1"] == 1, by_rank  # killed right after it
    (rank1_file,) = (work / "latents").glob("rank1-*.npz")
    with np.load(rank1_file) as data:  # rank 1 of 2 takes episodes 1 and 3
        assert data.files and {int(key.split("_")[0]) % 2 for key in data.files} == {1}
    # 2) One process resumes (windows are global, not per rank) and is SIGKILLed while it writes the
    #    derived dataset: pass 2 (`<work>/output`) has started, pass 1 (`output.pass1`) is not removed yet.
    args = ["claw-relabel", *relabel_args(block_world_with_actions, claw_ckpt, out)]
    kill_when(args, (work / "output").exists, log=tmp_path / "killed_write.log")
    assert not out.exists() and (work / "output").is_dir() and (work / "output.pass1").is_dir()
    # 3) A plain rerun (here keeping the side files, to count them) completes.
    relabel_cli(block_world_with_actions, claw_ckpt, out, "--keep_work_dir=true")
    np.testing.assert_allclose(
        parquet_column(out, "action"), parquet_column(relabelled[0], "action"), atol=1e-6
    )
    np.testing.assert_array_equal(parquet_column(out, "index"), np.arange(96))
    entries = side_file_windows(work)
    keys = [k for k, _ in entries]
    # Every window computed exactly once over the three runs: nothing lost, nothing redone.
    assert len(keys) == len(set(keys)) == 12 and sum(n for _, n in entries) == 96, sorted(entries)
    assert not (work / "output").exists() and not (work / "output.pass1").exists()
    assert json.loads((out / METADATA_FILE).read_text())["world_size"] == 1


@pytest.fixture(scope="module")
def block_world_kwargs(block_world_dataset, claw_ckpt):
    repo_id, root = block_world_dataset
    return dict(repo_id=repo_id, root=root, policy_path=str(claw_ckpt), output_repo_id="local/resumed",
                device="cpu", num_workers=0, batch_size=8, window=10, save_every=8,
                progress=False)  # fmt: skip


@pytest.fixture(scope="module")
def block_world_clean(block_world_kwargs, tmp_path_factory):
    return relabel_dataset(output_root=tmp_path_factory.mktemp("relabel") / "clean", **block_world_kwargs)


def interrupt_after(flushes: int):
    def hook(_: int, calls=[]) -> None:  # noqa: B006  (call counter)
        calls.append(1)
        if len(calls) == flushes:
            raise Interrupted

    return hook


def test_windows_missing_at_the_merge_are_named_and_a_rerun_completes_them(
    block_world_kwargs, block_world_clean, tmp_path, monkeypatch
):
    from claw_dataset_tools.relabel import job

    compute = job.compute_latents

    def a_rank_that_stopped(policy, frames, *args, **kwargs):  # episode 1's windows never get computed
        frames.windows = [w for w in frames.windows if w.episode != 1]
        return compute(policy, frames, *args, **kwargs)

    out = tmp_path / "out"
    monkeypatch.setattr(job, "compute_latents", a_rank_that_stopped)
    message = (
        "latents missing for 3 windows of episodes [1]; a rank failed or was stopped: rerun the same command"
    )
    with pytest.raises(RelabelError, match=re.escape(message)):
        relabel_dataset(output_root=out, **block_world_kwargs)
    assert not out.exists()
    monkeypatch.undo()
    computed = []
    relabel_dataset(output_root=out, on_flush=computed.append, **block_world_kwargs)
    assert computed[-1] == 24  # episode 1 only
    np.testing.assert_allclose(
        parquet_column(out, "action"), parquet_column(block_world_clean, "action"), atol=1e-6
    )


def test_a_work_dir_from_another_run_is_refused(
    block_world_kwargs, block_world_with_actions, claw_ckpt, tmp_path
):
    out = tmp_path / "out"
    work = tmp_path / "out.claw_relabel_work"
    with pytest.raises(Interrupted):
        relabel_dataset(output_root=out, on_flush=interrupt_after(1), **block_world_kwargs)
    saved = sorted(p.name for p in (work / "latents").iterdir())
    manifest = (work / "manifest.json").read_bytes()
    other_stride = save_tiny_claw(tmp_path / "stride3", stride=3)
    from lerobot_policy_claw.claw.modeling_claw import ClawPolicy

    retrained = ClawPolicy.from_pretrained(claw_ckpt)  # the same config, other weights
    with torch.no_grad():
        next(retrained.parameters()).add_(0.01)
    retrained.save_pretrained(tmp_path / "retrained")
    repo_id, root = block_world_with_actions
    cases = [
        ({"window": 12}, "['window']"),
        ({"policy_path": str(other_stride)}, "['frame_stride']"),
        ({"policy_path": str(tmp_path / "retrained")}, "['sha256']"),
        ({"repo_id": repo_id, "root": root}, "['dataset_root']"),
    ]
    for overrides, differs in cases:
        with pytest.raises(RelabelError) as err:
            relabel_dataset(output_root=out, **{**block_world_kwargs, **overrides})
        assert str(err.value) == (
            f"--work_dir={work} holds latents of a different run (differs in {differs}); delete it or pass "
            "another --work_dir to start over."
        ), overrides
        # Refused before anything is computed or written.
        assert sorted(p.name for p in (work / "latents").iterdir()) == saved
        assert (work / "manifest.json").read_bytes() == manifest and not out.exists()


def test_an_input_that_already_has_original_action_is_refused(relabelled, claw_ckpt, tmp_path):
    out, _ = relabelled
    again = tmp_path / "again"
    with pytest.raises(RelabelError) as err:
        relabel_dataset(
            "local/relabelled", out, str(claw_ckpt), "local/again", again, device="cpu", progress=False
        )
    assert str(err.value) == (
        f"--dataset.root={out} already has `original_action` (it is a claw-relabel output?); relabel the "
        "original dataset instead."
    )
    assert not again.exists() and not again.with_name("again.claw_relabel_work").exists()
