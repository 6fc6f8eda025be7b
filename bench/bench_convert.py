"""claw-convert-ssv2's throughput against the codec's own limit, its scaling with workers, and the
merge's cost against the number of parts, all in one run.

Writes `--clips` generated SSv2-like VP9 webm clips at 12 fps (240x320 by default), then measures,
each pass pinned to the cores named:
  * decode only: `video_io.decode_clip` on every clip (same resize), one core;
  * the ceiling, bare decode + resize + encode: the same decode, then each clip encoded to its own
    mp4 with PyAV and the codec settings LeRobot's writer uses (`RGBEncoderConfig`, one encoder
    thread), no dataset writer; one core;
  * conversion, 1 worker, 1 encoder thread (the whole engine in this process: parts, LeRobot's
    writer, journal, merge, report), one core;
  * conversion, N workers, each pinned to its own core (the engine's default), wall clock with the
    workers' start-up reported apart;
  * the merge curve: `claw_sim.writer.merge_parts` of 10, 40 and 85 copies of a small part (tiny
    clips: the metadata and the file counts are what grows with the parts).
It prints clips/s, clips/s per core, the ratios (conversion ÷ ceiling is the headline), the merge's
ms per clip at each part count and the projection for the full SSv2 download. Usage:

    .venv/bin/python bench/bench_convert.py [--clips 192] [--frames 45] [--workers 2] [--resize 64]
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

SSV2_CLIPS = 220_847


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


def decode_and_encode(videos: Path, size: tuple[int, int], out: Path) -> float:
    """The ceiling: decode + resize as the converter does, then a bare PyAV encode of each clip with
    LeRobot's encoder settings and one thread; nothing else."""
    from fractions import Fraction

    import av
    from lerobot.configs.video import RGBEncoderConfig

    from claw_dataset_tools.convert.video_io import decode_clip

    encoder = RGBEncoderConfig()
    options = encoder.get_codec_options(1, as_strings=True)
    out.mkdir()
    start = time.perf_counter()
    for path in sorted(videos.glob("*.webm")):
        clip, _ = decode_clip(path, size=size, target_fps=12)
        with av.open(str(out / f"{path.stem}.mp4"), "w") as container:
            stream = container.add_stream(encoder.vcodec, 12, options=options)
            stream.pix_fmt, stream.width, stream.height = encoder.pix_fmt, size[1], size[0]
            for t, frame in enumerate(clip):
                video_frame = av.VideoFrame.from_ndarray(frame, format="rgb24")
                video_frame.pts, video_frame.time_base = t, Fraction(1, 12)
                container.mux(stream.encode(video_frame))
            container.mux(stream.encode())
    return time.perf_counter() - start


def convert(videos: Path, labels: Path, root: Path, workers: int, resize: int, clips_per_part: int) -> tuple[float, dict]:
    from claw_dataset_tools.convert.ssv2_cli import ConvertSSv2Config, convert_ssv2

    cfg = ConvertSSv2Config(
        videos_dir=videos, labels_dir=labels, repo_id="local/bench", root=root, resize=resize,
        num_workers=workers, clips_per_part=clips_per_part,
    )  # fmt: skip
    start = time.perf_counter()
    report = convert_ssv2(cfg)
    return time.perf_counter() - start, report


def merge_curve(
    folder: Path, part_counts: list[int], clips_per_part: int, concatenate: bool = False
) -> list[tuple[int, int, float]]:
    """(parts, clips, seconds) of merging `parts` copies of one small part, for each count: with
    `claw_sim.writer.merge_parts`, or with `concatenate`, LeRobot's default merge (files packed)."""
    from lerobot.datasets.aggregate import aggregate_datasets

    from claw_sim.writer import create_dataset, merge_parts

    features = {"observation.image": {"dtype": "video", "shape": (32, 32, 3), "names": ["height", "width", "channels"]}}
    folder.mkdir(parents=True)
    part = folder / "part"
    dataset = create_dataset("local/merge", 12, features, part, encoder_threads=1)
    rng = np.random.default_rng(0)
    for e in range(clips_per_part):
        for frame in rng.integers(0, 256, size=(4, 32, 32, 3), dtype=np.uint8):
            dataset.add_frame({"observation.image": frame, "task": f"task {e % 7}"})
        dataset.save_episode()
    dataset.finalize()
    copies: list[Path] = []
    rows = []
    for count in part_counts:
        while len(copies) < count:
            copies.append(shutil.copytree(part, folder / f"copy-{len(copies):03d}"))
        out = folder / f"merged-{count}"
        start = time.perf_counter()
        if concatenate:
            aggregate_datasets(["local/merge"] * count, "local/merge", roots=copies[:count], aggr_root=out)
        else:
            merge_parts(copies[:count], "local/merge", out)
        rows.append((count, count * clips_per_part, time.perf_counter() - start))
        shutil.rmtree(out)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clips", type=int, default=192)
    ap.add_argument("--frames", type=int, default=45, help="frames per clip (SSv2 averages about 45 at 12 fps)")
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--resize", type=int, default=64)
    ap.add_argument("--workers", type=int, default=min(2, len(os.sched_getaffinity(0))))
    ap.add_argument("--clips_per_part", type=int, default=0, help="0: clips / (4 x workers)")
    ap.add_argument("--merge_parts", default="10,40,85", help="part counts of the merge curve")
    ap.add_argument("--merge_clips_per_part", type=int, default=50)
    ap.add_argument("--merge_default_parts", default="10,40", help="part counts for LeRobot's default merge ('' skips it)")
    ap.add_argument("--project_cores", type=int, default=32, help="cores of the machine the projection is for")
    args = ap.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    cores = sorted(os.sched_getaffinity(0))
    if args.workers > len(cores):
        sys.exit(f"--workers={args.workers} needs as many cores; this process may use {len(cores)}")

    from lerobot.configs.video import RGBEncoderConfig

    from claw_dataset_tools.convert.part_writer import quiet_libraries

    tmp = Path(tempfile.mkdtemp(prefix="bench_convert_"))
    try:
        videos, labels = make_clips(tmp / "input", args.clips, args.frames, args.height, args.width)
        per_part = args.clips_per_part or max(1, args.clips // (4 * args.workers))
        size = (args.resize, args.resize)
        # Import LeRobot before any clock starts (a spawned worker pays it in its start-up, reported apart).
        import lerobot.datasets.aggregate  # noqa: F401
        import lerobot.datasets.lerobot_dataset  # noqa: F401

        quiet_libraries()
        os.sched_setaffinity(0, cores[:1])  # one core: decode, the ceiling and the 1-worker conversion
        decode_s, frames = decode_only(videos, size)
        ceiling_s = decode_and_encode(videos, size, tmp / "bare")
        one_s, report = convert(videos, labels, tmp / "out_1", 1, args.resize, per_part)
        os.sched_setaffinity(0, cores)  # the engine pins each worker to its own core
        n_s, report_n = convert(videos, labels, tmp / f"out_{args.workers}", args.workers, args.resize, per_part)
        assert report["counts"]["converted"] == report_n["counts"]["converted"] == args.clips
        startup = report_n["timing"].get("worker_startup_seconds", [])  # absent in reports of older versions
        merge = merge_curve(tmp / "merge", [int(n) for n in args.merge_parts.split(",")], args.merge_clips_per_part)
        default_counts = [int(n) for n in args.merge_default_parts.split(",") if n]
        merge_default = merge_curve(tmp / "merge_default", default_counts, args.merge_clips_per_part, concatenate=True) if default_counts else []

        c = args.clips
        print(f"{c} clips x {args.frames} frames, {args.height}x{args.width} VP9 -> {args.resize}x{args.resize} "
              f"{RGBEncoderConfig().vcodec}, {per_part} clips/part, {len(cores)} cores")  # fmt: skip
        rows = [
            ("decode only (1 core)", decode_s, 1),
            ("decode + encode, bare (1 core, 1 thread)", ceiling_s, 1),
            ("convert, 1 worker (1 core, 1 thread)", one_s, 1),
            (f"convert, {args.workers} workers (1 core each)", n_s, args.workers),
        ]
        for name, seconds, used in rows:
            print(f"  {name:<42} {seconds:7.2f} s  {c / seconds:7.2f} clips/s  {c / seconds / used:7.2f} clips/s/core  {frames / seconds:8.1f} frames/s")
        print(f"  worker start-up (spawn + imports, each worker, inside the {args.workers}-worker time): "
              + ", ".join(f"{s:.2f} s" for s in startup))  # fmt: skip
        busy_1, busy_n = report["timing"]["busy_seconds"], report_n["timing"]["busy_seconds"]
        print(f"  part writers only: 1 worker {c / busy_1:.2f} clips/s; {args.workers} workers {c / busy_n:.2f} clips/s per busy worker")
        write_1, write_n = report["timing"]["convert_seconds_this_run"], report_n["timing"]["convert_seconds_this_run"]
        print(f"  writing the parts (wall clock): 1 worker {write_1:.2f} s; {args.workers} workers {write_n:.2f} s, "
              f"{write_n - max(startup, default=0.0):.2f} s after the start-up")  # fmt: skip
        print(f"  merge: 1-worker run {report['timing']['merge_seconds']:.2f} s, {args.workers}-worker run {report_n['timing']['merge_seconds']:.2f} s")
        print(f"  RATIO convert(1 worker) / bare decode + encode: {ceiling_s / one_s:.3f}   (part writers only: {ceiling_s / busy_1:.3f})")
        print(f"  ratio convert(1 worker) / decode only: {decode_s / one_s:.3f}")
        print(f"  RATIO {args.workers} workers / 1 worker, writing the parts, start-up excluded: "
              f"{write_1 / max(write_n - max(startup, default=0.0), 1e-9):.2f}x   (whole run, wall clock, start-up and merge "
              f"included: {one_s / n_s:.2f}x)")  # fmt: skip
        print("  merge curve (claw_sim.writer.merge_parts):")
        for parts, clips, seconds in merge:
            print(f"    {parts:3d} parts, {clips:5d} clips: {seconds:6.2f} s  {1e3 * seconds / clips:6.2f} ms/clip")
        if merge_default:
            print("  for comparison, LeRobot's default merge (aggregate_datasets packing the files):")
            for parts, clips, seconds in merge_default:
                print(f"    {parts:3d} parts, {clips:5d} clips: {seconds:6.2f} s  {1e3 * seconds / clips:6.2f} ms/clip")
        first, last = merge[0], merge[-1]
        growth = (last[2] / last[1]) / (first[2] / first[1])
        print(f"  RATIO merge ms/clip at {last[0]} parts / at {first[0]} parts: {growth:.2f}")
        per_core = c / one_s
        merge_per_clip = last[2] / last[1]
        convert_h = SSV2_CLIPS / (per_core * args.project_cores) / 3600
        merge_h = SSV2_CLIPS * merge_per_clip / 3600
        print(f"  projection, {SSV2_CLIPS:,} clips on {args.project_cores} cores at this run's 1-core rate: "
              f"conversion {convert_h:.2f} h + merge {merge_h:.2f} h (one process) = {convert_h + merge_h:.2f} h")  # fmt: skip
        size_mb = sum(f.stat().st_size for f in (tmp / "out_1").rglob("*") if f.is_file()) / 2**20
        print(f"  output size: {size_mb:.2f} MiB ({size_mb * 2**20 / frames:.0f} bytes/frame)")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
