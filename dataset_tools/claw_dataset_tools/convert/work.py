"""What the conversion engine is given, and how it refuses.

The work list (one `ClipItem` per clip, its order, the shard slices, its digest), the settings
(`EngineSettings` and its fingerprint, a worker's `PartSpec`, `settings_diff`) and the engine's two
errors, `ConversionError` and `WorkerDied`.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


class ConversionError(Exception):
    """A problem with the command line or the output folder; the message names the flag/file and the fix."""


class WorkerDied(Exception):
    """A part writer process died (killed, out of memory); the journaled parts are safe, rerun to resume."""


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


@dataclass
class EngineSettings:
    """Everything the engine needs; `fingerprint()` is what a resume or a merge must agree on."""

    tool: str
    repo_id: str
    root: Path
    camera_key: str
    size: tuple[int, int] | None  # (height, width); None: take the first readable clip's size
    fps: int | None  # None: take the first readable clip's rate
    crop: str
    column_features: dict[str, dict]
    source: dict[str, Any]  # front-end settings that shape the work list (dirs, split, ...)
    clips_per_part: int = 500
    num_workers: int = 1
    shard_index: int = 0
    num_shards: int = 1
    frame_count_tolerance: int = 1
    max_clip_mb: int = 4096
    work_dir: Path | None = None
    keep_parts: bool = False
    robot_type: str | None = None
    vcodec: str | None = None
    report_extra: dict[str, Any] = field(default_factory=dict)  # copied into the report, not fingerprinted

    def resolved_work_dir(self) -> Path:
        return Path(self.work_dir) if self.work_dir else Path(f"{self.root}.parts")

    def fingerprint(self) -> dict[str, Any]:
        return {
            "tool": self.tool,
            "repo_id": self.repo_id,
            "camera_key": self.camera_key,
            "size": list(self.size) if self.size else None,
            "fps": self.fps,
            "crop": self.crop,
            "columns": sorted(self.column_features),
            "source": self.source,
            "clips_per_part": self.clips_per_part,
            "frame_count_tolerance": self.frame_count_tolerance,
            "vcodec": self.vcodec,
            "robot_type": self.robot_type,
            "shard_index": self.shard_index,
            "num_shards": self.num_shards,
        }


@dataclass
class PartSpec:
    """What a worker needs to write one part (picklable)."""

    repo_id: str
    camera_key: str
    size: tuple[int, int]
    fps: int
    crop: str
    column_features: dict[str, dict]
    frame_count_tolerance: int
    max_clip_bytes: int
    robot_type: str | None
    vcodec: str | None


def settings_diff(old: dict, new: dict) -> str:
    """`key: old -> new` for every setting that differs, the text of the refusals."""
    keys = sorted(set(old) | set(new))
    return ", ".join(f"{k}: {old.get(k)!r} -> {new.get(k)!r}" for k in keys if old.get(k) != new.get(k))
