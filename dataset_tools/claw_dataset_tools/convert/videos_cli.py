"""claw-convert-videos: a folder of play recordings (robot or human) -> LeRobotDataset v3, one episode per video.

Examples:

```bash
# Robot play videos, 64x64, 10 fps, task text from <video>.txt sidecars where present:
claw-convert-videos --videos_dir=/data/play --repo_id=local/play --root=/data/lerobot/play --resize=64 --fps=10

# Mixed robot and human play, embodiment and task per video from a CSV (path,task,embodiment):
claw-convert-videos --videos_dir=/data/play --metadata_file=/data/play/meta.csv --embodiment=robot \
    --repo_id=local/play_mixed --root=/data/lerobot/play_mixed --resize=64 --fps=10 --num_workers=4
```

Rerunning the same command after a crash or kill resumes (docs/reference/claw-convert-ssv2.md
"Resume and kill safety"; the engine is the same).
"""

from dataclasses import dataclass
from pathlib import Path

from lerobot.configs import parser

from .cli_common import ConversionFlags, exit_with, expand_merge_from, require, run_converter
from .conversion import run_conversion
from .report import merge_shards
from .video_folder import COLUMN_FEATURES, DEFAULT_EXTENSIONS, build_video_items
from .work import ConversionError


@dataclass
class ConvertVideosConfig(ConversionFlags):
    # Folder searched recursively for videos.
    videos_dir: Path | None = None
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
    # Videos per part dataset (the unit of resume): recordings are longer than SSv2 clips.
    clips_per_part: int = 50


def convert_videos(cfg: ConvertVideosConfig) -> dict:
    """Runs the conversion (or the shard merge) described by `cfg`; returns the report."""
    repo_id, root = cfg.output()
    if cfg.merge_from:
        return merge_shards(expand_merge_from(cfg.merge_from), repo_id, root)
    videos_dir = Path(require(cfg.videos_dir, "--videos_dir"))
    extensions = tuple(e.strip() for e in cfg.extensions.split(",") if e.strip())
    items, extra = build_video_items(
        videos_dir, task=cfg.task, embodiment=cfg.embodiment, metadata_file=cfg.metadata_file,
        extensions=extensions, extra_columns=cfg.extra_columns,
    )  # fmt: skip
    if not items:
        raise ConversionError(f"no video with extension {'/'.join(extensions)} under --videos_dir={videos_dir}")
    source = {"videos_dir": str(videos_dir.resolve()), "task": cfg.task, "embodiment": cfg.embodiment,
              "metadata_file": str(cfg.metadata_file) if cfg.metadata_file else None,
              "extensions": list(extensions), "extra_columns": cfg.extra_columns}  # fmt: skip
    features = COLUMN_FEATURES if cfg.extra_columns else {}
    return run_conversion(items, cfg.engine_settings("claw-convert-videos", features, source, extra))


@parser.wrap()
def _main(cfg: ConvertVideosConfig) -> int:
    return run_converter("claw-convert-videos", convert_videos, cfg)


def main() -> None:
    exit_with(_main)


if __name__ == "__main__":
    main()
