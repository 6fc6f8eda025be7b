"""Relabel a LeRobotDataset with CLAW latent actions: the data `claw_act` pretrains on.

For every frame t of every episode, z_t = LAM(o_t, o_{t+s}) with s = the checkpoint's
`frame_stride`, read from the checkpoint's camera (`image_key`) through LeRobot's video decoding,
resized by `ClawPolicy.encode_latent_actions` exactly as the claw processor does. The output is a
new LeRobotDataset whose `action` is z (32-d, unit norm); an existing `action` is kept as
`original_action`.

Episode ends (paper: "consecutive pairs", silent on the last frames): the target index is clamped to
the episode's last frame, z_t = LAM(o_t, o_{min(t+s, L-1)}). The last frame is thus labelled with the
LAM's "nothing happens" latent LAM(o_{L-1}, o_{L-1}) and the s-1 frames before it with the motion to
the end of the episode; pairs never cross episodes.

Work is split into windows of consecutive pairs of one episode; each finished window's latents go
to a side file in the work directory (atomic renames), so an interrupted run continues where it
stopped. Under `accelerate launch` / `torchrun` every rank takes every world_size-th episode; rank 0
merges the side files and writes the dataset.

The pieces: `windows` (windows of pairs, each rank's episodes, a window's frames, the error),
`lam` (the checkpoint and batched inference), `output` (the side files and manifest, the derived
dataset). This module runs the whole job (`relabel_dataset`).
"""

from __future__ import annotations

import json
import logging
import shutil
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path

import torch

from .lam import checkpoint_identity, compute_latents, load_lam, resolve_dtype
from .output import (
    EPISODE_END_RULE,
    LATENT_KEY,
    METADATA_FILE,
    ORIGINAL_ACTION_KEY,
    LatentStore,
    assemble,
    check_manifest,
    write_dataset,
)
from .windows import RelabelError, WindowFrames, make_windows, read_frame_table, shard_episodes

logger = logging.getLogger(__name__)


def relabel_dataset(
    repo_id: str,
    root: str | Path | None,
    policy_path: str,
    output_repo_id: str,
    output_root: str | Path,
    *,
    policy_revision: str | None = None,
    camera_key: str | None = None,
    batch_size: int = 256,
    device: str = "auto",
    dtype: str = "auto",
    num_workers: int = 2,
    window: int = 256,
    video_backend: str | None = "pyav",
    work_dir: str | Path | None = None,
    keep_work_dir: bool = False,
    save_every: int = 4096,
    progress: bool = True,
    on_flush: Callable[[int], None] | None = None,
) -> Path | None:
    """Writes the relabelled dataset at `output_root` and returns it (None on ranks other than 0).

    Runs as one process or under `accelerate launch` / `torchrun` (one shard of episodes per rank).
    `on_flush(pairs_saved)` is called after each side-file write (progress hooks, tests).
    """
    from accelerate import PartialState
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.utils.constants import HF_LEROBOT_HOME

    if min(batch_size, window, save_every) < 1:
        raise RelabelError(
            f"--batch_size={batch_size}, --window={window} and --save_every={save_every} must be >= 1"
        )
    root = Path(root) if root is not None else HF_LEROBOT_HOME / repo_id
    output_root = Path(output_root)
    if output_root.exists():
        raise RelabelError(f"--output_root={output_root} already exists; choose a new folder or delete it.")
    work_dir = Path(work_dir) if work_dir else output_root.with_name(output_root.name + ".claw_relabel_work")

    state = PartialState(cpu=device == "cpu")
    torch_device = state.device if device in ("auto", "cpu") else torch.device(device)
    if torch_device.type == "cuda" and torch_device.index is None:
        torch_device = torch.device("cuda", state.local_process_index)
    autocast = resolve_dtype(dtype, torch_device)

    if not (root / "meta" / "info.json").is_file():
        raise RelabelError(
            f"--dataset.root={root} has no meta/info.json: point it at the LeRobotDataset folder"
        )
    source = LeRobotDataset(repo_id, root=root, video_backend=video_backend)
    meta = source.meta
    identity = checkpoint_identity(policy_path, policy_revision)
    lam_config = identity["config"]
    camera = camera_key or lam_config.get("image_key") or (meta.camera_keys[0] if meta.camera_keys else None)
    if camera not in meta.camera_keys:
        raise RelabelError(
            f"camera {camera!r} (from {'--camera_key' if camera_key else 'the checkpoint image_key'}) is not in "
            f"--dataset.root={root}; its cameras are {meta.camera_keys}. Pass --camera_key=<one of them>."
        )
    if ORIGINAL_ACTION_KEY in meta.features:
        raise RelabelError(
            f"--dataset.root={root} already has `{ORIGINAL_ACTION_KEY}` (it is a claw-relabel output?); relabel the "
            "original dataset instead."
        )
    stride = int(lam_config.get("frame_stride", 1))
    policy = load_lam(policy_path, torch_device, policy_revision)

    table = read_frame_table(root)
    lengths = {int(ep): int(n) for ep, n in table.groupby("episode_index").size().items()}
    all_windows = make_windows(lengths, sorted(lengths), window)
    mine = set(shard_episodes(sorted(lengths), state.process_index, state.num_processes))
    manifest = {
        "sha256": identity["sha256"],
        "dataset_root": str(root.resolve()),
        "camera_key": camera,
        "frame_stride": stride,
        "window": window,
        "total_frames": int(len(table)),
    }
    if state.is_main_process:
        check_manifest(work_dir, manifest)
    state.wait_for_everyone()
    check_manifest(work_dir, manifest)
    store = LatentStore(work_dir, state.process_index)
    already = store.load()
    todo = [w for w in all_windows if w.episode in mine and w.key not in already]
    if already:
        logger.info(
            "claw-relabel: resuming, %d of %d windows already in %s", len(already), len(all_windows), work_dir
        )
    frames = WindowFrames(meta, camera, todo, table, stride, video_backend, tolerance_s=1e-4)
    desc = f"claw-relabel rank {state.process_index}" if state.num_processes > 1 else "claw-relabel"
    compute_latents(
        policy,
        frames,
        store,
        batch_size,
        autocast,
        num_workers=num_workers,
        flush_pairs=save_every,
        progress=progress,
        desc=desc,
        on_flush=on_flush,
    )
    state.wait_for_everyone()

    result = None
    if state.is_main_process:
        latents = assemble(table, all_windows, store.load())
        staging = work_dir / "output"
        if staging.exists():
            shutil.rmtree(staging)  # a previous run died while writing; its latents are safe in latents/
        write_dataset(source, table, latents, output_repo_id, staging)
        record = {
            "format": 1,
            "lam": identity,
            "camera_key": camera,
            "frame_stride": stride,
            "latent_dim": int(latents.shape[1]),
            # CLAW's latents are unit-norm; the baselines' (objective lapo / adaworld) are not.
            "objective": lam_config.get("objective", "claw"),
            "latent_unit_norm": bool(getattr(policy, "unit_norm_latents", True)),
            "latent_key": LATENT_KEY,
            "original_action_key": ORIGINAL_ACTION_KEY if LATENT_KEY in meta.features else None,
            "episode_end": EPISODE_END_RULE,
            "episode_end_doc": "z_t = LAM(o_t, o_min(t+stride, L-1)); never across episodes",
            "source_dataset": {"repo_id": repo_id, "root": str(root.resolve())},
            "autocast": "bf16" if autocast is not None else "fp32",
            "device": str(torch_device),
            "world_size": state.num_processes,
            "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        }
        (staging / METADATA_FILE).write_text(json.dumps(record, indent=2))
        output_root.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(staging), str(output_root))  # a rename when --work_dir is on the same disk
        if not keep_work_dir:
            shutil.rmtree(work_dir)
        result = output_root
    state.wait_for_everyone()
    return result
