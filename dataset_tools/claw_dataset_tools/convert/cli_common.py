"""What the two converter CLIs share: the output/engine flags, their checks, and the exit codes."""

from __future__ import annotations

import glob
import logging
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from .work import ConversionError, EngineSettings, WorkerDied

DEFAULT_CAMERA_KEY = "observation.images.front"


@dataclass
class ConversionFlags:
    # Dataset name stored in the metadata (e.g. local/ssv2_train).
    repo_id: str | None = None
    # Output dataset folder; must not exist on the first run (a rerun resumes into it).
    root: Path | None = None
    # Camera key of the video feature.
    camera_key: str = DEFAULT_CAMERA_KEY
    # Square output size (e.g. 64); or give --height and --width. Unset: the first clip's native size.
    resize: int | None = None
    height: int | None = None
    width: int | None = None
    # none: squash to the output size; center: crop to its aspect ratio first.
    crop: str = "none"
    # Output frame rate; unset: the first clip's rate. Clips at other rates are resampled.
    fps: int | None = None
    # Parallel part writers on this machine (each decodes, encodes and writes its own parts).
    num_workers: int = 1
    # This machine's shard of the sorted clip list, and the number of shards.
    shard_index: int = 0
    num_shards: int = 1
    # Clips per part dataset: the unit of resume (a kill redoes at most the parts in flight).
    clips_per_part: int = 500
    # Where parts and the journal live until the final merge; default <root>.parts.
    work_dir: Path | None = None
    # Keep the part datasets after the merge (default: delete them).
    keep_parts: bool = False
    # Merge mode: a glob (or comma-separated list) of finished shard roots to merge into --root.
    merge_from: str | None = None
    # Decoded frames may differ from the container's promised count by this much before a clip is "truncated".
    frame_count_tolerance: int = 1
    # Skip clips whose decoded frames would need more memory than this.
    max_clip_mb: int = 4096
    # Video codec of the output (LeRobot's default, libsvtav1 / AV1, when unset).
    vcodec: str | None = None
    # robot_type in meta/info.json (aggregate_datasets merges only datasets with the same one).
    robot_type: str | None = None

    def output(self) -> tuple[str, Path]:
        """The checked (repo_id, root) pair."""
        if self.crop not in ("none", "center"):
            raise ConversionError(f"--crop={self.crop!r} must be none or center")
        return require(self.repo_id, "--repo_id"), Path(require(self.root, "--root"))

    def engine_settings(self, tool: str, column_features: dict, source: dict, report_extra) -> EngineSettings:
        repo_id, root = self.output()
        return EngineSettings(
            tool=tool, repo_id=repo_id, root=root, camera_key=self.camera_key,
            size=output_size(self.resize, self.height, self.width), fps=self.fps, crop=self.crop,
            column_features=column_features, source=source,
            clips_per_part=self.clips_per_part, num_workers=self.num_workers, shard_index=self.shard_index,
            num_shards=self.num_shards, frame_count_tolerance=self.frame_count_tolerance,
            max_clip_mb=self.max_clip_mb, work_dir=self.work_dir, keep_parts=self.keep_parts, vcodec=self.vcodec,
            report_extra=report_extra, robot_type=self.robot_type,
        )  # fmt: skip


def run_converter(tool: str, convert: Callable[[ConversionFlags], dict], cfg: ConversionFlags) -> int:
    """Exit code of a converter run: 0 if anything was written, 1 if nothing usable, 2 bad input, 3 a dead worker."""
    try:
        report = convert(cfg)
    except ConversionError as exc:
        print(f"{tool}: error: {exc}", file=sys.stderr)
        return 2
    except WorkerDied as exc:
        print(f"{tool}: error: {exc}", file=sys.stderr)
        return 3
    return 0 if report["counts"]["converted"] > 0 else 1


def exit_with(code_fn: Callable[[], int]) -> None:
    logging.basicConfig(level=logging.WARNING)
    sys.exit(code_fn())


def output_size(resize: int | None, height: int | None, width: int | None) -> tuple[int, int] | None:
    """(height, width) from --resize or --height/--width; None keeps the native size."""
    if resize is not None and (height is not None or width is not None):
        raise ConversionError("give either --resize or --height/--width, not both")
    if resize is not None:
        if resize < 8:
            raise ConversionError(f"--resize={resize} is too small (at least 8)")
        return (resize, resize)
    if (height is None) != (width is None):
        raise ConversionError("--height and --width go together")
    if height is not None:
        if min(height, width) < 8:
            raise ConversionError(f"--height={height} --width={width}: each must be at least 8")
        return (height, width)
    return None


def expand_merge_from(pattern: str) -> list[Path]:
    paths: list[str] = []
    for piece in (p.strip() for p in pattern.split(",")):
        if piece:
            paths.extend(sorted(glob.glob(piece)) or [piece])
    return [Path(p) for p in paths if Path(p).is_dir()]


def require(value, flag: str):
    if value is None or value == "":
        raise ConversionError(f"{flag} is required")
    return value
