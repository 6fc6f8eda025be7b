"""The LAM claw-relabel runs: its checkpoint (files, sha256 identity, policy) and batched inference.

The checkpoint is a local pretrained_model folder or a Hub repo id. Inference picks the dtype, turns
a batch of frame pairs into latents (`encode_window_pairs`) and loops over the windows, batching
pairs across them and flushing finished windows to the side files.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F  # noqa: N812
from tqdm import tqdm

from .output import LatentStore
from .windows import RelabelError, Window, WindowFrames, target_indices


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
    from lerobot.policies.factory import get_policy_class

    import lerobot_policy_claw  # noqa: F401  (registers the claw types)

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


def encode_window_pairs(
    policy, prev: torch.Tensor, nxt: torch.Tensor, autocast: torch.dtype | None
) -> torch.Tensor:
    """(B, 3, H, W) uint8 pairs → (B, D) float32 latents: unit-norm for CLAW; the LAPO / AdaWorld
    baselines' latents as their world model reads them (quantised codes, posterior means)."""
    device = next(policy.parameters()).device
    frames = (
        torch.stack([prev, nxt], dim=1).to(device, non_blocking=True).float().div_(255.0)
    )  # (B, 2, 3, H, W)
    with torch.autocast(device.type, dtype=autocast or torch.float32, enabled=autocast is not None):
        z = policy.encode_latent_actions(frames)[:, 0]  # (B, D)
    if not getattr(policy, "unit_norm_latents", True):
        return z.float().cpu()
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
        z = encode_window_pairs(
            policy, torch.cat([p for p, _ in take]), torch.cat([q for _, q in take]), autocast
        )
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
