"""What the conversion engine is told: `EngineSettings` (and its fingerprint) and a worker's `PartSpec`."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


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
