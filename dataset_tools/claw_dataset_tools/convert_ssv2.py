"""claw-convert-ssv2: Something-Something V2 (as downloaded) -> LeRobotDataset v3, one episode per clip.

Examples:

```bash
# One machine, 64x64 like the paper, 8 parallel part writers:
claw-convert-ssv2 --videos_dir=/data/20bn-something-something-v2 --labels_dir=/data/labels \
    --repo_id=local/ssv2_train --root=/data/lerobot/ssv2_train --split=train --resize=64 --num_workers=8

# Many machines: machine I of N writes a shard, then one machine merges them (same flags on every shard):
claw-convert-ssv2 ... --root=/data/shards/ssv2_train_3 --shard_index=3 --num_shards=8
claw-convert-ssv2 --merge_from='/data/shards/ssv2_train_*' --repo_id=local/ssv2_train --root=/data/lerobot/ssv2_train
```

Rerunning the same command after a crash or kill resumes; see docs/convert-ssv2.md.
"""

import logging
import sys
from dataclasses import dataclass
from pathlib import Path

from lerobot.configs import parser

from .cli_common import expand_merge_from, output_size, require
from .conversion import ConversionError, EngineSettings, WorkerDied, merge_shards, run_conversion
from .ssv2_labels import COLUMN_FEATURES, build_ssv2_items

DEFAULT_CAMERA_KEY = "observation.images.front"


@dataclass
class ConvertSSv2Config:
    # Folder of <id>.webm clips (the extracted 20bn-something-something-v2 folder).
    videos_dir: Path | None = None
    # Folder with something-something-v2-{train,validation,test}.json and labels.json.
    labels_dir: Path | None = None
    # Dataset name stored in the metadata (e.g. local/ssv2_train).
    repo_id: str | None = None
    # Output dataset folder; must not exist on the first run (a rerun resumes into it).
    root: Path | None = None
    # train | validation | test (test has no labels: its task text is --unlabeled_task).
    split: str = "train"
    # Camera key of the video feature.
    camera_key: str = DEFAULT_CAMERA_KEY
    # Square output size (e.g. 64); or give --height and --width. Unset: the first clip's native size.
    resize: int | None = None
    height: int | None = None
    width: int | None = None
    # none: squash to the output size; center: crop to its aspect ratio first.
    crop: str = "none"
    # Output frame rate; unset: the first clip's rate (12 for SSv2). Other rates are resampled.
    fps: int | None = None
    # Task text of clips without a label (the test split).
    unlabeled_task: str = "unlabeled"
    # Parallel part writers on this machine (each decodes, encodes and writes its own parts).
    num_workers: int = 1
    # This machine's shard of the sorted clip ids, and the number of shards.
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
    # File extension of the clips.
    video_ext: str = "webm"


def convert_ssv2(cfg: ConvertSSv2Config) -> dict:
    """Runs the conversion (or the shard merge) described by `cfg`; returns the report."""
    repo_id, root = require(cfg.repo_id, "--repo_id"), Path(require(cfg.root, "--root"))
    if cfg.merge_from:
        return merge_shards(expand_merge_from(cfg.merge_from), repo_id, root)
    if cfg.crop not in ("none", "center"):
        raise ConversionError(f"--crop={cfg.crop!r} must be none or center")
    items, extra = build_ssv2_items(
        require(cfg.videos_dir, "--videos_dir"), require(cfg.labels_dir, "--labels_dir"), cfg.split,
        unlabeled_task=cfg.unlabeled_task, video_ext=cfg.video_ext,
    )  # fmt: skip
    if not items:
        raise ConversionError(f"the {cfg.split} label file lists no clips")
    settings = EngineSettings(
        tool="claw-convert-ssv2", repo_id=repo_id, root=root, camera_key=cfg.camera_key,
        size=output_size(cfg.resize, cfg.height, cfg.width), fps=cfg.fps, crop=cfg.crop,
        column_features=COLUMN_FEATURES,
        source={"videos_dir": str(Path(cfg.videos_dir).resolve()), "labels_dir": str(Path(cfg.labels_dir).resolve()),
                "split": cfg.split, "unlabeled_task": cfg.unlabeled_task},
        clips_per_part=cfg.clips_per_part, num_workers=cfg.num_workers, shard_index=cfg.shard_index,
        num_shards=cfg.num_shards, frame_count_tolerance=cfg.frame_count_tolerance, max_clip_mb=cfg.max_clip_mb,
        work_dir=cfg.work_dir, keep_parts=cfg.keep_parts, vcodec=cfg.vcodec, report_extra=extra,
    )  # fmt: skip
    return run_conversion(items, settings)


@parser.wrap()
def _main(cfg: ConvertSSv2Config) -> int:
    try:
        report = convert_ssv2(cfg)
    except ConversionError as exc:
        print(f"claw-convert-ssv2: error: {exc}", file=sys.stderr)
        return 2
    except WorkerDied as exc:
        print(f"claw-convert-ssv2: error: {exc}", file=sys.stderr)
        return 3
    return 0 if report["counts"]["converted"] > 0 else 1


def main() -> None:
    logging.basicConfig(level=logging.WARNING)
    sys.exit(_main())


if __name__ == "__main__":
    main()
