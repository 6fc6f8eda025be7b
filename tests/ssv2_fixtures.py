"""Generated Something-Something V2 fixtures in the real layout (VP9 webm at 12 fps + label JSONs).

Each clip is a moving bar whose colour encodes the clip number, so decoded frames of two
conversions can be compared and a clip can be recognised in the output.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from tiny_policies import TINY_CLAW_FLAGS

TEMPLATES = [
    "Pushing [something] from left to right",
    "Putting [something] on a surface",
    "Tearing [something] into two pieces",
]


def clip_frames(seed: int, num_frames: int, height: int = 48, width: int = 64) -> np.ndarray:
    """(T, H, W, 3) uint8: a bar moving right over a flat background, colours from `seed`."""
    rng = np.random.default_rng(seed)
    background = rng.integers(20, 120, size=3)
    bar = rng.integers(140, 256, size=3)
    frames = np.empty((num_frames, height, width, 3), dtype=np.uint8)
    for t in range(num_frames):
        frames[t] = background
        x = (4 * t) % (width - 8)
        frames[t, :, x : x + 8] = bar
    return frames


def write_video(path: Path, frames: np.ndarray, fps: int = 12, codec: str = "libvpx-vp9") -> Path:
    """Encodes `frames` with PyAV (VP9 webm by default, like the SSv2 download)."""
    import av

    path.parent.mkdir(parents=True, exist_ok=True)
    with av.open(str(path), "w") as container:
        stream = container.add_stream(codec, rate=fps)
        stream.height, stream.width = frames.shape[1:3]
        stream.pix_fmt = "yuv420p"
        if codec == "libvpx-vp9":
            stream.options = {"crf": "32", "deadline": "realtime", "cpu-used": "8"}
        for image in frames:
            for packet in stream.encode(av.VideoFrame.from_ndarray(image, format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return path


def make_ssv2(
    root: Path,
    train_ids: list[int],
    validation_ids: list[int] = (),
    test_ids: list[int] = (),
    num_frames: int = 8,
    height: int = 48,
    width: int = 64,
    bracketed_class_keys: bool = False,
) -> tuple[Path, Path]:
    """Writes `<root>/videos/<id>.webm` and `<root>/labels/*.json`; returns (videos_dir, labels_dir).

    `labels.json` keys are the templates without brackets, as in the real download, unless
    `bracketed_class_keys`.
    """
    videos, labels = root / "videos", root / "labels"
    labels.mkdir(parents=True, exist_ok=True)
    classes = {
        (t if bracketed_class_keys else t.replace("[", "").replace("]", "")): str(i)
        for i, t in enumerate(TEMPLATES)
    }
    (labels / "labels.json").write_text(json.dumps(classes, indent=1))
    for split, ids in (("train", train_ids), ("validation", validation_ids), ("test", test_ids)):
        entries = []
        for clip_id in ids:
            template = TEMPLATES[clip_id % len(TEMPLATES)]
            if split == "test":
                entries.append({"id": str(clip_id)})
            else:
                label = template.replace("[something]", f"object {clip_id}")
                entries.append(
                    {
                        "id": str(clip_id),
                        "label": label,
                        "template": template,
                        "placeholders": [f"object {clip_id}"],
                    }
                )
            write_video(
                videos / f"{clip_id}.webm", clip_frames(clip_id, num_frames + clip_id % 3, height, width)
            )
        (labels / f"something-something-v2-{split}.json").write_text(
            json.dumps(entries, indent=1, ensure_ascii=False)
        )
    return videos, labels


def expected_task(clip_id: int) -> str:
    return TEMPLATES[clip_id % len(TEMPLATES)].replace("[something]", f"object {clip_id}")


def expected_class(clip_id: int) -> int:
    return clip_id % len(TEMPLATES)


def expected_length(clip_id: int, num_frames: int = 8) -> int:
    return num_frames + clip_id % 3


def read_episodes(
    root: Path,
    repo_id: str = "local/x",
    key_column: str = "ssv2.video_id",
    camera_key: str = "observation.images.front",
) -> list[dict]:
    """Every episode of the dataset at `root`, in order: key, task, extra columns and uint8 frames (T, 3, H, W)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset(repo_id, root=root, video_backend="pyav", return_uint8=True)
    episodes: list[dict] = []
    for i in range(len(dataset)):
        item = dataset[i]
        ep = int(item["episode_index"])
        if ep == len(episodes):
            episodes.append({"key": item.get(key_column), "task": item["task"], "frames": [], "items": []})
        episodes[ep]["frames"].append(item[camera_key].numpy())
        episodes[ep]["items"].append({k: v for k, v in item.items() if k != camera_key})
    for ep in episodes:
        ep["frames"] = np.stack(ep["frames"])
    return episodes


TINY_CLAW = ["--policy.type=claw", *TINY_CLAW_FLAGS, "--policy.image_size=16", "--policy.diagnostics_freq=0",
             "--policy.adversarial_steps=10",
             "--policy.device=cpu", "--wandb.enable=false", "--num_workers=0", "--batch_size=4", "--log_freq=1"]  # fmt: skip


def train_claw_two_steps(repo_id: str, root: Path, out: Path) -> None:
    """`lerobot-train --policy.type=claw` reads the converted dataset as it is (extra columns included)."""
    from conftest import run_cli

    dataset = [f"--dataset.repo_id={repo_id}", f"--dataset.root={root}", "--dataset.video_backend=pyav"]
    proc = run_cli(
        ["lerobot-train", *TINY_CLAW, *dataset, "--steps=2", "--save_freq=2", f"--output_dir={out}"],
        timeout=600,
    )
    assert "step:2 " in proc.stdout + proc.stderr
    assert (out / "checkpoints" / "000002" / "pretrained_model" / "model.safetensors").is_file()


def open_in_dataset_viz(repo_id: str, root: Path, out: Path) -> None:
    """`lerobot-dataset-viz --save 1` writes a non-trivial .rrd for episode 0."""
    from conftest import run_cli

    run_cli(["lerobot-dataset-viz", "--repo-id", repo_id, "--root", str(root), "--episode-index", "0", "--save", "1",
             "--output-dir", str(out), "--num-workers", "0"], timeout=600)  # fmt: skip
    (rrd,) = out.glob("*.rrd")
    assert rrd.stat().st_size > 1000
