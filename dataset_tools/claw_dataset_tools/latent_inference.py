"""Running the LAM over windows of frames: dtype choice, one batch of pairs, the batched loop with flushes."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np
import torch
import torch.nn.functional as F  # noqa: N812
from tqdm import tqdm

from .latent_store import LatentStore
from .relabel_errors import RelabelError
from .relabel_windows import Window, target_indices
from .window_frames import WindowFrames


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
