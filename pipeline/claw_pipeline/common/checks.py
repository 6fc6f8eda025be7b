"""Stage checks: whether a finished stage's output is really there.

A resumed run skips a stage only when its check passes, so every command that runs stages
(claw-demo, claw-paper-eval) uses these same checks.
"""

import json
from pathlib import Path

# Where lerobot-train leaves the last checkpoint of a run.
CKPT = Path("checkpoints/last/pretrained_model")


def dataset_check(root: Path, needs: tuple[str, ...] = (), without: tuple[str, ...] = ()):
    """A LeRobotDataset with frames at `root`, with every feature in `needs` and none in `without`."""
    def check() -> None:
        info = Path(root) / "meta" / "info.json"
        if not info.is_file():
            raise FileNotFoundError(f"no LeRobotDataset at {root} (missing {info})")
        meta = json.loads(info.read_text())
        if meta.get("total_frames", 0) <= 0:
            raise ValueError(f"the dataset at {root} has no frames")
        features = meta.get("features", {})
        missing, extra = [k for k in needs if k not in features], [k for k in without if k in features]
        if missing or extra:
            raise ValueError(f"the dataset at {root} lacks {missing} / still has {extra} (features: {sorted(features)})")
    return check


def ckpt_check(run: Path):
    """The lerobot-train run at `run` saved its last checkpoint's weights."""
    def check() -> None:
        weights = Path(run) / CKPT / "model.safetensors"
        if not weights.is_file():
            raise FileNotFoundError(f"no checkpoint weights at {weights}")
    return check


def json_check(path: Path, read=None):
    """The stage wrote a JSON file that `read` (default: json.loads) accepts."""
    def check() -> None:
        if read is not None:
            read(path)
        elif not Path(path).is_file():
            raise FileNotFoundError(f"no output at {path}")
        else:
            json.loads(Path(path).read_text())
    return check
