"""Conversion throughput of claw-convert-ssv2 on generated SSv2-like clips, against decode alone.

Writes `--clips` VP9 webm clips at 12 fps (240x320 by default, near SSv2's 240-pixel height), then
in one run measures:
  * decode-only: `video_io.decode_clip` on every clip (same resize), one process;
  * conversion with 1 worker and with N workers (the full engine: parts, LeRobot writer with AV1
    encoding, journal, final aggregation).
It prints clips/s, frames/s and the ratios conversion / decode-only. Usage:

    .venv/bin/python bench/bench_convert.py [--clips 24] [--frames 45] [--workers 2] [--resize 64]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))


def make_clips(folder: Path, clips: int, frames: int, height: int, width: int) -> tuple[Path, Path]:
    from ssv2_fixtures import write_video

    videos, labels = folder / "videos", folder / "labels"
    videos.mkdir(parents=True)
    labels.mkdir()
    rng = np.random.default_rng(0)
    entries = []
    for i in range(clips):
        # A textured scene with a moving block: closer to real footage than flat colour for the codecs.
        base = rng.integers(0, 256, size=(height // 8, width // 8, 3), dtype=np.uint8)
        scene = np.kron(base, np.ones((8, 8, 1), dtype=np.uint8))
        clip = np.repeat(scene[None], frames, axis=0)
        for t in range(frames):
            x = (6 * t + 10 * i) % (width - 40)
            clip[t, height // 3 : height // 3 + 40, x : x + 40] = (255, 255 - 5 * i % 255, 0)
        write_video(videos / f"{1000 + i}.webm", clip)
        entries.append({"id": str(1000 + i), "label": f"Moving block {i}", "template": "Moving [something]", "placeholders": ["block"]})
    (labels / "something-something-v2-train.json").write_text(json.dumps(entries))
    (labels / "labels.json").write_text(json.dumps({"Moving something": "0"}))
    return videos, labels


def decode_only(videos: Path, size: tuple[int, int]) -> tuple[float, int]:
    from claw_dataset_tools.convert.video_io import decode_clip

    start, frames = time.perf_counter(), 0
    for path in sorted(videos.glob("*.webm")):
        clip, _ = decode_clip(path, size=size, target_fps=12)
        frames += len(clip)
    return time.perf_counter() - start, frames


def convert(videos: Path, labels: Path, root: Path, workers: int, resize: int, clips_per_part: int) -> tuple[float, dict]:
    from claw_dataset_tools.convert.ssv2_cli import ConvertSSv2Config, convert_ssv2

    cfg = ConvertSSv2Config(
        videos_dir=videos, labels_dir=labels, repo_id="local/bench", root=root, resize=resize,
        num_workers=workers, clips_per_part=clips_per_part,
    )  # fmt: skip
    start = time.perf_counter()
    report = convert_ssv2(cfg)
    return time.perf_counter() - start, report


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clips", type=int, default=24)
    ap.add_argument("--frames", type=int, default=45, help="frames per clip (SSv2 averages about 45 at 12 fps)")
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--resize", type=int, default=64)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--clips_per_part", type=int, default=0, help="0: clips / (2 x workers)")
    args = ap.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")

    tmp = Path(tempfile.mkdtemp(prefix="bench_convert_"))
    try:
        videos, labels = make_clips(tmp / "input", args.clips, args.frames, args.height, args.width)
        per_part = args.clips_per_part or max(1, args.clips // (2 * args.workers))
        size = (args.resize, args.resize)
        # Import LeRobot before any clock starts: a worker pays it once per run, not per clip.
        start = time.perf_counter()
        import lerobot.datasets.aggregate  # noqa: F401
        import lerobot.datasets.lerobot_dataset  # noqa: F401

        import_s = time.perf_counter() - start
        decode_s, frames = decode_only(videos, size)
        one_s, report = convert(videos, labels, tmp / "out_1", 1, args.resize, per_part)
        n_s, report_n = convert(videos, labels, tmp / f"out_{args.workers}", args.workers, args.resize, per_part)
        assert report["counts"]["converted"] == report_n["counts"]["converted"] == args.clips
        rows = [("decode only (1 process)", decode_s), ("convert, 1 worker", one_s), (f"convert, {args.workers} workers", n_s)]
        print(f"{args.clips} clips x {args.frames} frames, {args.height}x{args.width} VP9 -> {args.resize}x{args.resize} AV1, "
              f"{per_part} clips/part, {os.cpu_count()} CPUs")  # fmt: skip
        for name, seconds in rows:
            print(f"  {name:<26} {seconds:7.2f} s  {args.clips / seconds:7.2f} clips/s  {frames / seconds:8.1f} frames/s")
        print(f"  merge time inside the 1-worker run: {report['timing']['merge_seconds']:.2f} s")
        print(f"  LeRobot import (paid once by each spawned worker, inside the N-worker time): {import_s:.2f} s")
        print(f"  ratio convert(1 worker) / decode-only throughput: {decode_s / one_s:.3f}")
        print(f"  ratio convert({args.workers} workers) / decode-only throughput: {decode_s / n_s:.3f}")
        print(f"  speed-up {args.workers} workers / 1 worker (wall clock): {one_s / n_s:.2f}x")
        for name, rep in (("1 worker", report), (f"{args.workers} workers", report_n)):
            busy = rep["timing"]["busy_seconds"]
            print(f"  {name}: {args.clips / busy:.2f} clips/s per busy worker (part writer time {busy:.2f} s, no start-up)")
        size_mb = sum(f.stat().st_size for f in (tmp / "out_1").rglob("*") if f.is_file()) / 2**20
        print(f"  output size: {size_mb:.2f} MiB ({size_mb * 2**20 / frames:.0f} bytes/frame)")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
