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
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pandas as pd
import torch
import torch.nn.functional as F  # noqa: N812
from tqdm import tqdm

logger = logging.getLogger(__name__)

LATENT_KEY = "action"
ORIGINAL_ACTION_KEY = "original_action"
METADATA_FILE = "meta/claw_relabel.json"
EPISODE_END_RULE = "clamp_to_last_frame"
MANIFEST = "manifest.json"


class RelabelError(ValueError):
    """Bad input to the relabel: the message names the flag or file and the fix."""


@dataclass(frozen=True)
class Window:
    """Pairs t in [start, stop) of one episode; frames `frame_rows[k]` for k in [start, last]."""

    episode: int
    start: int
    stop: int
    length: int  # episode length L

    @property
    def key(self) -> str:
        return f"{self.episode}:{self.start}"


def target_indices(length: int, stride: int) -> np.ndarray:
    """Index of o_{t+s} for every t of an episode of `length` frames, clamped to the last frame."""
    return np.minimum(np.arange(length) + stride, length - 1)


def shard_episodes(episodes: Sequence[int], rank: int, world_size: int) -> list[int]:
    """Episodes of one rank: every world_size-th, so long and short episodes spread evenly."""
    if not 0 <= rank < world_size:
        raise ValueError(f"rank {rank} outside world size {world_size}")
    return list(episodes)[rank::world_size]


def make_windows(lengths: dict[int, int], episodes: Sequence[int], window: int) -> list[Window]:
    """Splits each episode's pairs into windows of at most `window` pairs."""
    out = []
    for ep in episodes:
        n = lengths[ep]
        out.extend(Window(ep, start, min(start + window, n), n) for start in range(0, n, window))
    return out


# --- the LAM checkpoint -------------------------------------------------------------------------


def resolve_checkpoint_file(path: str, filename: str, revision: str | None = None) -> Path:
    """A file of a checkpoint given as a local folder or a Hub repo id (cache only when offline)."""
    if Path(path).is_dir():
        file = Path(path) / filename
        if not file.is_file():
            raise RelabelError(
                f"--policy.path={path}: no {filename} in that folder (expected a pretrained_model folder)"
            )
        return file
    from huggingface_hub import hf_hub_download

    try:
        return Path(hf_hub_download(repo_id=path, filename=filename, revision=revision))
    except Exception as e:  # noqa: BLE001  (hub errors come in many types; all mean "not found")
        raise RelabelError(
            f"--policy.path={path} is neither a local folder nor a Hub model with {filename} ({type(e).__name__}: {e}). "
            "Pass the claw run's checkpoints/last/pretrained_model folder."
        ) from e


def checkpoint_identity(path: str, revision: str | None = None) -> dict:
    """What the output records about the LAM: where it came from, the weights' sha256, its config."""
    weights = resolve_checkpoint_file(path, "model.safetensors", revision)
    config = json.loads(resolve_checkpoint_file(path, "config.json", revision).read_text())
    digest = hashlib.sha256()
    with open(weights, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return {
        "path": str(Path(path).resolve()) if Path(path).is_dir() else path,
        "source": "local" if Path(path).is_dir() else "hub",
        "revision": revision,
        "sha256": digest.hexdigest(),
        "config": config,
    }


def load_lam(path: str, device: torch.device, revision: str | None = None):
    """The `claw` policy of `path` in eval mode; refuses other policy types with the fix."""
    import lerobot_policy_claw  # noqa: F401  (registers the claw types)
    from lerobot.policies.factory import get_policy_class

    config = json.loads(resolve_checkpoint_file(path, "config.json", revision).read_text())
    if config.get("type") != "claw":
        raise RelabelError(
            f"--policy.path={path} is a {config.get('type')!r} checkpoint; claw-relabel needs a `claw` latent action "
            "model (trained with `lerobot-train --policy.type=claw` on action-free video)."
        )
    policy = get_policy_class("claw").from_pretrained(path, revision=revision)
    policy.to(device)
    policy.eval()
    return policy


# --- reading frames through LeRobot ------------------------------------------------------------


def read_frame_table(root: Path) -> pd.DataFrame:
    """index / episode_index / frame_index / timestamp (+ action) of every row, in parquet order.

    The order is the one `lerobot.datasets.dataset_tools.add_features` assigns new values in.
    """
    files = sorted((root / "data").glob("*/*.parquet"))
    if not files:
        raise RelabelError(
            f"--dataset.root={root}: no data/*/*.parquet files; is it a LeRobotDataset v3 folder?"
        )
    frames = [pd.read_parquet(f) for f in files]
    return pd.concat(frames, ignore_index=True)


class WindowFrames(torch.utils.data.Dataset):
    """Decodes the frames a window needs (uint8, channels first) with LeRobot's decoders."""

    def __init__(
        self,
        meta,
        camera_key: str,
        windows: list[Window],
        table: pd.DataFrame,
        stride: int,
        video_backend: str | None,
        tolerance_s: float,
    ):
        """`meta` is the dataset's `LeRobotDatasetMetadata` (read here, not kept: workers get plain data)."""
        self.repo_id, self.root, self.camera_key = meta.repo_id, Path(meta.root), camera_key
        self.windows, self.stride = windows, stride
        self.video_backend, self.tolerance_s = video_backend, tolerance_s
        root = self.root
        self.is_video = camera_key in meta.video_keys
        by_episode = table.groupby("episode_index")
        self.timestamps = {
            ep: np.asarray(g.sort_values("frame_index")["timestamp"], dtype=np.float64)
            for ep, g in by_episode
        }
        self.rows = {ep: np.asarray(g.sort_values("frame_index")["index"]) for ep, g in by_episode}
        self.video = {}
        if self.is_video:
            for ep in {w.episode for w in windows}:
                info = meta.episodes[int(ep)]
                self.video[ep] = (
                    root / meta.get_video_file_path(int(ep), camera_key),
                    info[f"videos/{camera_key}/from_timestamp"],
                )
        self._dataset = None  # image datasets: opened lazily in each worker

    def __len__(self) -> int:
        return len(self.windows)

    def frame_range(self, w: Window) -> tuple[int, int]:
        return w.start, int(target_indices(w.length, self.stride)[w.stop - 1])

    def __getitem__(self, i: int) -> dict:
        w = self.windows[i]
        first, last = self.frame_range(w)
        if self.is_video:
            from lerobot.datasets.video_utils import decode_video_frames

            path, offset = self.video[w.episode]
            ts = (offset + self.timestamps[w.episode][first : last + 1]).tolist()
            frames = decode_video_frames(path, ts, self.tolerance_s, self.video_backend, return_uint8=True)
        else:
            if self._dataset is None:
                from lerobot.datasets.lerobot_dataset import LeRobotDataset

                self._dataset = LeRobotDataset(self.repo_id, root=self.root)
            rows = self.rows[w.episode][first : last + 1]
            frames = torch.stack(
                [(self._dataset[int(r)][self.camera_key] * 255).round().to(torch.uint8) for r in rows]
            )
        return {"index": i, "frames": frames}  # (n, 3, H, W) uint8


# --- side files ---------------------------------------------------------------------------------


class LatentStore:
    """Latents of finished windows in `<work_dir>/latents/*.npz`, written atomically."""

    def __init__(self, work_dir: Path, rank: int):
        self.dir = work_dir / "latents"
        self.dir.mkdir(parents=True, exist_ok=True)
        self.rank = rank

    def save(self, latents: dict[str, np.ndarray]) -> Path:
        name = f"rank{self.rank}-{time.time_ns()}-{uuid.uuid4().hex[:8]}"
        tmp = self.dir / f".{name}.tmp.npz"
        np.savez(tmp, **{k.replace(":", "_"): v for k, v in latents.items()})
        final = self.dir / f"{name}.npz"
        os.replace(tmp, final)  # a kill leaves at most a hidden .tmp file, never a half chunk
        return final

    def load(self) -> dict[str, np.ndarray]:
        out: dict[str, np.ndarray] = {}
        for file in sorted(self.dir.glob("rank*.npz")):
            with np.load(file) as data:
                for k in data.files:
                    out.setdefault(k.replace("_", ":"), data[k])
        return out


def check_manifest(work_dir: Path, manifest: dict) -> None:
    """Resuming is only valid with the same checkpoint, dataset, camera, stride and window size."""
    file = work_dir / MANIFEST
    if file.is_file():
        old = json.loads(file.read_text())
        if old != manifest:
            diff = sorted(k for k in set(old) | set(manifest) if old.get(k) != manifest.get(k))
            raise RelabelError(
                f"--work_dir={work_dir} holds latents of a different run (differs in {diff}); delete it or pass "
                "another --work_dir to start over."
            )
        return
    work_dir.mkdir(parents=True, exist_ok=True)
    tmp = work_dir / f".{MANIFEST}.{uuid.uuid4().hex[:8]}"
    tmp.write_text(json.dumps(manifest, indent=2, sort_keys=True))
    os.replace(tmp, file)


# --- inference ----------------------------------------------------------------------------------


def resolve_dtype(dtype: str, device: torch.device) -> torch.dtype | None:
    """bf16 autocast where it pays off (CUDA with bf16 support); None means plain fp32."""
    if dtype not in ("auto", "bf16", "fp32"):
        raise RelabelError(f"--dtype={dtype}: choose auto, bf16 or fp32")
    if dtype == "fp32":
        return None
    if dtype == "bf16":
        return torch.bfloat16
    if device.type == "cuda" and torch.cuda.is_bf16_supported():
        return torch.bfloat16
    return None


def encode_pairs(policy, prev: torch.Tensor, nxt: torch.Tensor, autocast: torch.dtype | None) -> torch.Tensor:
    """(B, 3, H, W) uint8 pairs → (B, D) float32 unit-norm latents."""
    device = next(policy.parameters()).device
    frames = (
        torch.stack([prev, nxt], dim=1).to(device, non_blocking=True).float().div_(255.0)
    )  # (B, 2, 3, H, W)
    with torch.autocast(device.type, dtype=autocast or torch.float32, enabled=autocast is not None):
        z = policy.encode_latent_actions(frames)[:, 0]  # (B, D)
    # bf16 rounding moves the norm by ~1e-3; the targets must be on the sphere.
    return F.normalize(z.float(), dim=-1).cpu()


def iterate_pairs(
    loader, windows: list[Window], stride: int
) -> Iterator[tuple[Window, torch.Tensor, torch.Tensor]]:
    """(window, o_t, o_target) per window, from decoded window frames."""
    for item in loader:
        w = windows[int(item["index"])]
        frames = item["frames"]
        t = np.arange(w.start, w.stop)
        tgt = target_indices(w.length, stride)[w.start : w.stop]
        yield w, frames[t - w.start], frames[tgt - w.start]


def compute_latents(
    policy,
    frames: WindowFrames,
    store: LatentStore,
    batch_size: int,
    autocast: torch.dtype | None,
    num_workers: int = 0,
    flush_pairs: int = 4096,
    progress: bool = True,
    desc: str = "claw-relabel",
    on_flush: Callable[[int], None] | None = None,
) -> int:
    """Runs the LAM over every window of `frames`, batching pairs across windows; returns pairs done."""
    windows = frames.windows
    loader = torch.utils.data.DataLoader(
        frames,
        batch_size=None,
        shuffle=False,
        num_workers=num_workers,
        prefetch_factor=4 if num_workers else None,
        persistent_workers=False,
    )
    total = sum(w.stop - w.start for w in windows)
    bar = tqdm(total=total, desc=desc, unit="frame", disable=not progress)
    queue: list[tuple[Window, torch.Tensor, torch.Tensor]] = []  # pairs waiting for a batch
    queued = 0
    results: dict[Window, list[torch.Tensor]] = {}
    done: dict[str, np.ndarray] = {}
    done_pairs = flushed = 0

    def run_batch(n: int) -> None:
        nonlocal queued, done_pairs
        take, owners, size = [], [], 0
        while queue and size < n:
            w, prev, nxt = queue[0]
            k = min(n - size, prev.shape[0])
            take.append((prev[:k], nxt[:k]))
            owners.append((w, k))
            if k == prev.shape[0]:
                queue.pop(0)
            else:
                queue[0] = (w, prev[k:], nxt[k:])
            size += k
        z = encode_pairs(policy, torch.cat([p for p, _ in take]), torch.cat([q for _, q in take]), autocast)
        offset = 0
        for w, k in owners:
            results.setdefault(w, []).append(z[offset : offset + k])
            offset += k
            if sum(r.shape[0] for r in results[w]) == w.stop - w.start:
                done[w.key] = torch.cat(results.pop(w)).numpy()
        queued -= size
        done_pairs += size
        bar.update(size)

    def flush() -> None:
        nonlocal flushed
        if done:
            store.save(dict(done))
            flushed += sum(v.shape[0] for v in done.values())
            done.clear()
            if on_flush is not None:
                on_flush(flushed)

    for w, prev, nxt in iterate_pairs(loader, windows, frames.stride):
        queue.append((w, prev, nxt))
        queued += prev.shape[0]
        while queued >= batch_size:
            run_batch(batch_size)
            if sum(v.shape[0] for v in done.values()) >= flush_pairs:
                flush()
    while queued:
        run_batch(batch_size)
    flush()
    bar.close()
    return done_pairs


# --- writing the derived dataset ----------------------------------------------------------------


def assemble(table: pd.DataFrame, windows: list[Window], stored: dict[str, np.ndarray]) -> np.ndarray:
    """Latents of every row of `table` (parquet order) from the windows' side-file entries."""
    missing = [w for w in windows if w.key not in stored]
    if missing:
        episodes = sorted({w.episode for w in missing})
        raise RelabelError(
            f"latents missing for {len(missing)} windows of episodes {episodes[:10]}{'...' if len(episodes) > 10 else ''}; "
            "a rank failed or was stopped: rerun the same command to complete them."
        )
    per_episode: dict[int, list[np.ndarray]] = {}
    for w in sorted(windows, key=lambda w: (w.episode, w.start)):
        per_episode.setdefault(w.episode, []).append(stored[w.key])
    episode_latents = {ep: np.concatenate(parts) for ep, parts in per_episode.items()}
    dim = next(iter(episode_latents.values())).shape[1]
    out = np.empty((len(table), dim), dtype=np.float32)
    for ep, rows in table.groupby("episode_index").indices.items():
        frame_index = table["frame_index"].to_numpy()[rows]
        out[rows] = episode_latents[int(ep)][frame_index]
    return out


def write_dataset(
    source, table: pd.DataFrame, latents: np.ndarray, output_repo_id: str, staging: Path
) -> None:
    """Derived dataset of `source` (a `LeRobotDataset`) at `staging`.

    `action` = latents, the old `action` → `original_action`, statistics recomputed.
    """
    from lerobot.datasets import dataset_tools

    latent_info = {
        "dtype": "float32",
        "shape": (latents.shape[1],),
        "names": [f"z{i}" for i in range(latents.shape[1])],
    }
    if LATENT_KEY in source.meta.features:
        # add_features refuses an existing name even when the same call removes it: two passes.
        info = dict(source.meta.features[LATENT_KEY])
        original = np.stack(table[LATENT_KEY].to_numpy()).astype(np.float32)
        first = staging.with_name(staging.name + ".pass1")
        if first.exists():
            shutil.rmtree(first)
        moved = dataset_tools.modify_features(
            source,
            add_features={ORIGINAL_ACTION_KEY: (original, info)},
            remove_features=[LATENT_KEY],
            output_dir=first,
            repo_id=output_repo_id,
        )
        out = dataset_tools.add_features(
            moved, {LATENT_KEY: (latents, latent_info)}, output_dir=staging, repo_id=output_repo_id
        )
        shutil.rmtree(first)
    else:
        out = dataset_tools.add_features(
            source, {LATENT_KEY: (latents, latent_info)}, output_dir=staging, repo_id=output_repo_id
        )
    dataset_tools.recompute_stats(out)


# --- the whole job ------------------------------------------------------------------------------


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
