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

Rerunning the same command after a crash or kill resumes; see docs/reference/claw-convert-ssv2.md
"Resume and kill safety".
"""

from dataclasses import dataclass
from pathlib import Path

from lerobot.configs import parser

from .cli_common import ConversionFlags, exit_with, expand_merge_from, require, run_converter
from .conversion import run_conversion
from .report import merge_shards
from .ssv2_labels import COLUMN_FEATURES, build_ssv2_items
from .work import ConversionError


@dataclass
class ConvertSSv2Config(ConversionFlags):
    # Folder of <id>.webm clips (the extracted 20bn-something-something-v2 folder).
    videos_dir: Path | None = None
    # Folder with something-something-v2-{train,validation,test}.json and labels.json.
    labels_dir: Path | None = None
    # train | validation | test (test has no labels: its task text is --unlabeled_task).
    split: str = "train"
    # Task text of clips without a label (the test split).
    unlabeled_task: str = "unlabeled"
    # File extension of the clips.
    video_ext: str = "webm"


def convert_ssv2(cfg: ConvertSSv2Config) -> dict:
    """Runs the conversion (or the shard merge) described by `cfg`; returns the report."""
    repo_id, root = cfg.output()
    if cfg.merge_from:
        return merge_shards(expand_merge_from(cfg.merge_from), repo_id, root)
    videos_dir = Path(require(cfg.videos_dir, "--videos_dir"))
    labels_dir = Path(require(cfg.labels_dir, "--labels_dir"))
    items, extra = build_ssv2_items(
        videos_dir, labels_dir, cfg.split, unlabeled_task=cfg.unlabeled_task, video_ext=cfg.video_ext
    )
    if not items:
        raise ConversionError(f"the {cfg.split} label file lists no clips")
    source = {"videos_dir": str(videos_dir.resolve()), "labels_dir": str(labels_dir.resolve()),
              "split": cfg.split, "unlabeled_task": cfg.unlabeled_task}  # fmt: skip
    return run_conversion(items, cfg.engine_settings("claw-convert-ssv2", COLUMN_FEATURES, source, extra))


@parser.wrap()
def _main(cfg: ConvertSSv2Config) -> int:
    return run_converter("claw-convert-ssv2", convert_ssv2, cfg)


def main() -> None:
    exit_with(_main)


if __name__ == "__main__":
    main()
