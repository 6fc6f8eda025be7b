"""The engine's work list: one `ClipItem` per clip, its order, the shard slices and its digest."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from typing import Any

# Skip reasons produced by the front-ends (video_io adds empty_file / undecodable / truncated / too_large).
MISSING_VIDEO = "missing_video"
MISSING_LABEL = "missing_label"
UNSAFE_ID = "unsafe_id"
BAD_ENTRY = "bad_entry"
DUPLICATE_ID = "duplicate_id"


@dataclass
class ClipItem:
    """One clip of the work list. `columns` are constant per-episode values written on every frame."""

    key: str
    path: str | None
    task: str
    columns: dict[str, Any] = field(default_factory=dict)
    skip_reason: str | None = None
    skip_detail: str = ""


def sort_key(key: str) -> tuple:
    """SSv2 ids are integers: order them numerically, everything else by text after them."""
    return (0, int(key), "") if key.isascii() and key.isdigit() else (1, 0, key)


def shard_slice(num_items: int, shard_index: int, num_shards: int) -> tuple[int, int]:
    """Contiguous, deterministic slice [lo, hi) of shard `shard_index` out of `num_shards`."""
    return num_items * shard_index // num_shards, num_items * (shard_index + 1) // num_shards


def items_digest(items: list[ClipItem]) -> str:
    h = hashlib.sha256()
    for it in items:
        h.update(json.dumps([it.key, it.path, it.task, it.columns, it.skip_reason], sort_keys=True).encode())
    return h.hexdigest()
