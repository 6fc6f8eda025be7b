"""One part of a conversion: a few clips decoded and written as a small finalized LeRobotDataset.

Runs in the engine's process or in a spawned worker; progress ticks go to a queue (one per clip).
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import numpy as np

from claw_sim.writer import add_frames, create_dataset

from .journal import debug_kill, stat_clip
from .video_io import ClipError, decode_clip
from .work import ClipItem, PartSpec

_episode_count = 0
_progress_queue = None
_startup_seconds = None  # a worker's start-up (LeRobot and codec imports), reported with its first part


def set_progress_sink(sink) -> None:
    """Where `convert_part` ticks one per clip: a queue (workers), a bar adapter (in process), or None."""
    global _progress_queue
    _progress_queue = sink


def init_worker(queue, cores_queue=None, pool_started: float | None = None) -> None:
    """A spawned worker's start: its share of the cores (taken from `cores_queue`) and the imports
    every part needs. The start-up, from `pool_started` (the parent's `time.time()` when it made the
    pool: process spawn and imports included), goes with the worker's first part to the report."""
    global _startup_seconds
    set_progress_sink(queue)
    if cores_queue is not None:
        cores = cores_queue.get()
        if cores:
            os.sched_setaffinity(0, cores)
    import lerobot.datasets.lerobot_dataset  # noqa: F401

    quiet_libraries()
    if pool_started is not None:
        _startup_seconds = round(time.time() - pool_started, 3)


def quiet_libraries() -> None:
    import logging

    import datasets

    datasets.utils.logging.disable_progress_bar()
    datasets.utils.logging.set_verbosity_error()
    logging.getLogger("lerobot").setLevel(logging.WARNING)


def convert_part(part_index: int, items: list[ClipItem], part_root: str, spec: PartSpec) -> dict:
    """Writes the clips of one part into a fresh LeRobotDataset at `part_root`; returns its journal record.

    A clip is decoded completely before its first frame is added, so a decode failure leaves no trace
    in the dataset. A part where every clip was skipped leaves no folder behind. The record's `inputs`
    holds [size, mtime_ns] of every clip read, taken before decoding (journal.changed_clips: resume checks them).
    """
    global _episode_count, _startup_seconds
    started = time.perf_counter()
    root = Path(part_root)
    if root.exists():
        shutil.rmtree(root)
    features = {
        spec.camera_key: {
            "dtype": "video",
            "shape": (*spec.size, 3),
            "names": ["height", "width", "channels"],
        },
        **spec.column_features,
    }
    dataset = None
    episodes, skipped, inputs = [], [], {}
    max_bytes = spec.max_clip_bytes
    for item in items:
        if item.skip_reason is not None:
            skipped.append(_skip_record(item, item.skip_reason, item.skip_detail))
            _report_progress()
            continue
        inputs[item.path] = stat_clip(item.path)
        try:
            frames, probe = decode_clip(
                item.path, size=spec.size, target_fps=spec.fps, crop=spec.crop,
                frame_count_tolerance=spec.frame_count_tolerance, max_bytes=max_bytes,
            )  # fmt: skip
        except ClipError as exc:
            skipped.append(_skip_record(item, exc.reason, str(exc)))
            _report_progress()
            continue
        if dataset is None:
            dataset = _create_dataset(root, features, spec)
        values = {
            name: (
                value
                if spec.column_features[name]["dtype"] == "string"
                else np.array([value], dtype=np.int64)
            )
            for name, value in item.columns.items()
        }
        add_frames(dataset, ({spec.camera_key: frame, "task": item.task, **values} for frame in frames))
        dataset.save_episode()
        episodes.append(
            {
                "key": item.key,
                "task": item.task,
                "frames": int(len(frames)),
                "source_frames": probe.expected_frames,
                "source_fps": round(probe.fps, 3),
                "source_size": [probe.height, probe.width],
            }
        )
        _episode_count += 1
        debug_kill("after_episodes", _episode_count)
        _report_progress()
    if dataset is not None:
        dataset.finalize()
    seconds = round(time.perf_counter() - started, 3)
    record = {
        "kind": "part", "part": part_index, "episodes": episodes, "skipped": skipped, "inputs": inputs,
        "seconds": seconds,
    }  # fmt: skip
    if _startup_seconds is not None:  # a worker's first part: its start-up and the cores it runs on
        record["worker_startup_seconds"], _startup_seconds = _startup_seconds, None
        record["worker_cores"] = sorted(os.sched_getaffinity(0))
    return record


def _create_dataset(root: Path, features: dict, spec: PartSpec):
    # Streaming encoder with a queue that never drops, threads = this process's cores (claw_sim.writer).
    return create_dataset(
        repo_id=spec.repo_id, fps=spec.fps, features=features, root=root, robot_type=spec.robot_type,
        vcodec=spec.vcodec,
    )  # fmt: skip


def _skip_record(item: ClipItem, reason: str, detail: str) -> dict:
    return {"key": item.key, "path": item.path, "reason": reason, "detail": detail}


def _report_progress() -> None:
    if _progress_queue is not None:
        _progress_queue.put(1)
