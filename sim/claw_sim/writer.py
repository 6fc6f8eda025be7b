"""How every dataset writer of the project calls LeRobot's: the recorders (`claw-sim-record`,
`claw-record-env`) and the converters (`claw-convert-ssv2`, `claw-convert-videos`).

All of them write offline: the frames of an episode exist before it is saved, faster than real time.
So they use LeRobot's own writer options (docs/reference/claw-convert-ssv2.md, "The writer"):

- `streaming_encoding=True`: frames go straight to the encoder thread, no PNG round trip and no
  second encode from the PNGs;
- `encoder_queue_maxsize=0`, an unbounded queue: LeRobot's default queue (30 frames) drops frames
  when the encoder falls behind, which an offline writer would always hit. Unbounded, nothing is
  dropped, and `add_frames` gives the back-pressure instead: it waits while the encoder is more than
  `ENCODER_BACKLOG_FRAMES` behind, so the queue's copies stay few and the encoder is never more than
  that behind when LeRobot's `save_episode` waits for it (a fixed 120 s in 0.6.1, after which it
  would take an unfinished video);
- `encoder_threads` set explicitly, to this process's share of the cores (a worker pinned to one core
  encodes with one thread instead of as many as the machine has);
- `video_files_size_in_mb=PART_VIDEO_FILE_MB`: LeRobot appends each episode's video to the current
  file by re-muxing the whole file, so a part's cost per episode grows with the episodes already in
  its file; a small cap bounds it;
- the merge keeps each part's files (`concatenate_videos=False, concatenate_data=False`): LeRobot's
  merge otherwise rewrites the growing destination for every part, a cost per clip that grows with
  the number of parts.

LeRobot 0.6.1's streaming encoder returns no image statistics for an episode of a single frame
(it needs two), and the episode's metadata then lacks the columns the others have, so the part
cannot be written; `_stats_for_one_frame_episodes` computes that episode's statistics the way the
encoder thread does for longer ones.

One shim, `skip_needless_image_embedding`: LeRobot 0.6.1 runs a `datasets.map` over every frame of
every episode to embed image bytes, also when the dataset has no image column (a video-only dataset
has none); the shim skips the map only then, so what is written is the same.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterable
from pathlib import Path

import numpy as np

# LeRobot's per-episode append re-muxes the current video file; capped here, a part's episodes stay
# about equally cheap (docs/log/2026-12-25-writer-at-codec-speed.md).
PART_VIDEO_FILE_MB = 1.0


# How far LeRobot's encoder thread may fall behind `add_frames` (frames per camera).
ENCODER_BACKLOG_FRAMES = 64


def cores_of_this_process() -> int:
    """The CPU cores this process may run on (its affinity, e.g. a worker pinned to one core)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def create_dataset(
    repo_id: str, fps: int, features: dict, root: Path, robot_type: str | None = None,
    vcodec: str | None = None, encoder_threads: int | None = None,
):  # fmt: skip
    """`LeRobotDataset.create` for an offline writer (the options in the module docstring)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    skip_needless_image_embedding()
    kwargs = {}
    if vcodec:
        from lerobot.configs.video import RGBEncoderConfig

        kwargs["rgb_encoder"] = RGBEncoderConfig(vcodec=vcodec)
    dataset = LeRobotDataset.create(
        repo_id=repo_id, fps=fps, features=features, root=root, robot_type=robot_type, use_videos=True,
        streaming_encoding=True, encoder_queue_maxsize=0,
        encoder_threads=encoder_threads or cores_of_this_process(),
        video_files_size_in_mb=PART_VIDEO_FILE_MB, **kwargs,
    )  # fmt: skip
    encoder = getattr(dataset.writer, "_streaming_encoder", None)
    if encoder is not None:
        _stats_for_one_frame_episodes(encoder)
    return dataset


def _stats_for_one_frame_episodes(encoder) -> None:
    """Wraps this encoder's `start_episode` / `feed_frame` / `finish_episode` so that an RGB episode
    of one frame gets the image statistics LeRobot's encoder thread computes for longer episodes (it
    skips them below two frames, which leaves that episode's metadata without the columns the others
    have)."""
    start, feed, finish = encoder.start_episode, encoder.feed_frame, encoder.finish_episode
    first: dict[str, list] = {}  # video key -> [first frame, frames fed] in the current episode

    def start_episode(*args, **kwargs):
        first.clear()
        return start(*args, **kwargs)

    def feed_frame(video_key, image):
        kept = first.setdefault(video_key, [None, 0])
        if kept[1] == 0:
            kept[0] = np.array(image, copy=True)
        kept[1] += 1
        feed(video_key, image)

    def finish_episode():
        results = finish()
        for video_key, (path, stats) in list(results.items()):
            frame, count = first.get(video_key, (None, 0))
            if stats is None and count == 1 and frame is not None and frame.dtype == np.uint8 and frame.ndim == 3:
                results[video_key] = (path, _frame_stats(frame))
        return results

    encoder.start_episode, encoder.feed_frame, encoder.finish_episode = start_episode, feed_frame, finish_episode


def _frame_stats(frame: np.ndarray) -> dict:
    """The statistics LeRobot's encoder thread computes from an episode's frames, for one frame."""
    from lerobot.datasets.compute_stats import RunningQuantileStats, auto_downsample_height_width

    chw = frame if frame.shape[0] in (1, 3) else frame.transpose(2, 0, 1)  # the thread takes either
    small = auto_downsample_height_width(chw)
    stats = RunningQuantileStats()
    stats.update(small.transpose(1, 2, 0).reshape(-1, small.shape[0]))
    return stats.get_statistics()


def add_frames(dataset, frames: Iterable[dict]) -> None:
    """`dataset.add_frame` for each frame, waiting while LeRobot's streaming encoder has more than
    `ENCODER_BACKLOG_FRAMES` frames of a camera still to encode (back-pressure instead of a drop).

    Reads the encoder's queues, which LeRobot 0.6.1 keeps private (`tests/test_writer.py` checks
    they are there); a dead encoder thread is not waited for (LeRobot's next call raises its error).
    """
    encoder = getattr(getattr(dataset, "writer", None), "_streaming_encoder", None)
    for frame in frames:
        dataset.add_frame(frame)
        if encoder is None:
            continue
        for key, queue in encoder._frame_queues.items():  # the current episode's queues
            thread = encoder._threads.get(key)
            while queue.qsize() > ENCODER_BACKLOG_FRAMES and (thread is None or thread.is_alive()):
                time.sleep(0.001)


def merge_parts(part_roots: list[Path], repo_id: str, root: Path) -> None:
    """Merges finished part datasets, in the given order, into a new dataset at `root`, keeping each
    part's data and video files as they are (copied once; only LeRobot's episode metadata is still
    rewritten per part)."""
    from lerobot.datasets.aggregate import aggregate_datasets

    aggregate_datasets(
        repo_ids=[repo_id] * len(part_roots), aggr_repo_id=repo_id, roots=list(part_roots), aggr_root=root,
        concatenate_videos=False, concatenate_data=False,
    )  # fmt: skip


def skip_needless_image_embedding() -> None:
    """Makes LeRobot's writer skip its per-frame image-embedding map on datasets without image columns.

    Idempotent. Leaves LeRobot alone where its writer no longer calls the 0.6.1 `embed_images`
    (a later release that changed it needs no shim).
    """
    from lerobot.datasets import dataset_writer, io_utils

    if getattr(dataset_writer.embed_images, "_claw_shim", False):
        return
    if dataset_writer.embed_images is not io_utils.embed_images:
        return
    original = io_utils.embed_images

    def embed_images(dataset):
        from datasets.features.features import require_storage_embed

        if any(require_storage_embed(feature) for feature in dataset.features.values()):
            return original(dataset)
        return dataset

    embed_images._claw_shim = True
    dataset_writer.embed_images = embed_images
