"""claw-convert-videos: a folder of play recordings (robot or human) -> LeRobotDataset v3, one episode per video.

Examples:

```bash
# Robot play videos, 64x64, 10 fps, task text from <video>.txt sidecars where present:
claw-convert-videos --videos_dir=/data/play --repo_id=local/play --root=/data/lerobot/play --resize=64 --fps=10

# Mixed robot and human play, embodiment and task per video from a CSV (path,task,embodiment):
claw-convert-videos --videos_dir=/data/play --metadata_file=/data/play/meta.csv --embodiment=robot \
    --repo_id=local/play_mixed --root=/data/lerobot/play_mixed --resize=64 --fps=10 --num_workers=4
```

Rerunning the same command after a crash or kill resumes; see docs/convert-videos.md.
"""

import logging
import sys
from dataclasses import dataclass
from pathlib import Path

from lerobot.configs import parser

from .cli_common import expand_merge_from, output_size, require
from .conversion import ConversionError, EngineSettings, WorkerDied, merge_shards, run_conversion
from .video_folder import COLUMN_FEATURES, DEFAULT_EXTENSIONS, build_video_items

DEFAULT_CAMERA_KEY = "observation.images.front"


@dataclass
class ConvertVideosConfig:
    # Folder searched recursively for videos.
    videos_dir: Path | None = None
    # Dataset name stored in the metadata (e.g. local/play).
    repo_id: str | None = None
    # Output dataset folder; must not exist on the first run (a rerun resumes into it).
    root: Path | None = None
    # Output frame rate; unset: the first video's rate (rounded). Videos at other rates are resampled.
    fps: int | None = None
    # Camera key of the video feature.
    camera_key: str = DEFAULT_CAMERA_KEY
    # Square output size (e.g. 64); or give --height and --width. Unset: the first video's native size.
    resize: int | None = None
    height: int | None = None
    width: int | None = None
    # none: squash to the output size; center: crop to its aspect ratio first.
    crop: str = "none"
    # Task text of videos without a metadata entry or <stem>.txt sidecar.
    task: str = "play"
    # Embodiment tag of videos without one in --metadata_file (e.g. robot, human).
    embodiment: str = "robot"
    # CSV (path,task,embodiment) or JSON ({path: task} or {path: {task, embodiment}}); paths relative to videos_dir.
    metadata_file: Path | None = None
    # Comma-separated extensions to pick up.
    extensions: str = ",".join(DEFAULT_EXTENSIONS)
    # Write the per-frame string columns `embodiment` and `source_video`; false: image-only dataset
    # (mergeable with claw-sim-record play data) with the embodiment appended to the task as " [tag]".
    extra_columns: bool = True
    # robot_type in meta/info.json (aggregate_datasets merges only datasets with the same one).
    robot_type: str | None = None
    # Parallel part writers on this machine.
    num_workers: int = 1
    shard_index: int = 0
    num_shards: int = 1
    # Videos per part dataset (the unit of resume).
    clips_per_part: int = 50
    work_dir: Path | None = None
    keep_parts: bool = False
    # Merge mode: a glob (or comma-separated list) of finished shard roots to merge into --root.
    merge_from: str | None = None
    frame_count_tolerance: int = 1
    # Skip videos whose decoded (resized) frames would need more memory than this.
    max_clip_mb: int = 4096
    vcodec: str | None = None


def convert_videos(cfg: ConvertVideosConfig) -> dict:
    """Runs the conversion (or the shard merge) described by `cfg`; returns the report."""
    repo_id, root = require(cfg.repo_id, "--repo_id"), Path(require(cfg.root, "--root"))
    if cfg.merge_from:
        return merge_shards(expand_merge_from(cfg.merge_from), repo_id, root)
    if cfg.crop not in ("none", "center"):
        raise ConversionError(f"--crop={cfg.crop!r} must be none or center")
    videos_dir = Path(require(cfg.videos_dir, "--videos_dir"))
    extensions = tuple(e.strip() for e in cfg.extensions.split(",") if e.strip())
    items, extra = build_video_items(
        videos_dir, task=cfg.task, embodiment=cfg.embodiment, metadata_file=cfg.metadata_file,
        extensions=extensions, extra_columns=cfg.extra_columns,
    )  # fmt: skip
    if not items:
        raise ConversionError(
            f"no video with extension {'/'.join(extensions)} under --videos_dir={videos_dir}"
        )
    settings = EngineSettings(
        tool="claw-convert-videos", repo_id=repo_id, root=root, camera_key=cfg.camera_key,
        size=output_size(cfg.resize, cfg.height, cfg.width), fps=cfg.fps, crop=cfg.crop,
        column_features=COLUMN_FEATURES if cfg.extra_columns else {},
        source={"videos_dir": str(videos_dir.resolve()), "task": cfg.task, "embodiment": cfg.embodiment,
                "metadata_file": str(cfg.metadata_file) if cfg.metadata_file else None,
                "extensions": list(extensions), "extra_columns": cfg.extra_columns},
        clips_per_part=cfg.clips_per_part, num_workers=cfg.num_workers, shard_index=cfg.shard_index,
        num_shards=cfg.num_shards, frame_count_tolerance=cfg.frame_count_tolerance, max_clip_mb=cfg.max_clip_mb,
        work_dir=cfg.work_dir, keep_parts=cfg.keep_parts, vcodec=cfg.vcodec, report_extra=extra,
        robot_type=cfg.robot_type,
    )  # fmt: skip
    return run_conversion(items, settings)


@parser.wrap()
def _main(cfg: ConvertVideosConfig) -> int:
    try:
        report = convert_videos(cfg)
    except ConversionError as exc:
        print(f"claw-convert-videos: error: {exc}", file=sys.stderr)
        return 2
    except WorkerDied as exc:
        print(f"claw-convert-videos: error: {exc}", file=sys.stderr)
        return 3
    return 0 if report["counts"]["converted"] > 0 else 1


def main() -> None:
    logging.basicConfig(level=logging.WARNING)
    sys.exit(_main())


if __name__ == "__main__":
    main()
