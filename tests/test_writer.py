"""claw_sim.writer: LeRobot's writer with the offline options every recorder and converter uses."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

CAMERA = "observation.images.front"


def _frames(episode: int, length: int) -> np.ndarray:
    """Smooth, episode-specific frames (a codec keeps them close), different in every frame."""
    y, x = np.mgrid[0:32, 0:48]
    t = np.arange(length)[:, None, None]
    channels = [
        128 + 90 * np.sin(x / 6 + t / 5 + episode), 128 + 90 * np.cos(y / 5 + t / 9 + episode / 2), 60 + 2 * t + 10 * episode + 0 * x
    ]  # fmt: skip
    return np.stack(np.broadcast_arrays(*channels), -1).round().astype(np.uint8)


def _write(root: Path, lengths: list[int], first_episode: int = 0):
    from claw_sim.writer import add_frames, create_dataset

    features = {CAMERA: {"dtype": "video", "shape": (32, 48, 3), "names": ["height", "width", "channels"]}}
    dataset = create_dataset("local/w", 10, features, root, encoder_threads=1)
    for i, length in enumerate(lengths):
        episode = first_episode + i  # all at once: far faster than real time
        add_frames(dataset, ({CAMERA: frame, "task": f"episode {episode}"} for frame in _frames(episode, length)))
        dataset.save_episode()
    dataset.finalize()


def _episodes(root: Path) -> list[np.ndarray]:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset("local/w", root=root, video_backend="pyav", return_uint8=True)
    out: list[list[np.ndarray]] = []
    for i in range(len(dataset)):
        item = dataset[i]
        if int(item["episode_index"]) == len(out):
            out.append([])
        out[-1].append(item[CAMERA].numpy().transpose(1, 2, 0))
    return [np.stack(frames) for frames in out]


def _assert_frames_match(episodes: list[np.ndarray], lengths: list[int]) -> None:
    assert [len(e) for e in episodes] == lengths
    for i, frames in enumerate(episodes):
        source = _frames(i, len(frames))
        err = np.abs(frames.astype(int) - source.astype(int)).mean()
        assert err < 5, f"episode {i}: mean abs error {err:.1f} against the frames written"


def test_an_encoder_stall_loses_no_frame(tmp_path, monkeypatch):
    """The frames of an offline writer arrive faster than real time; when the encoder stalls (here
    0.15 s on three frames, as a slow disk would), LeRobot's default 30-frame queue drops frames
    after 0.1 s; the writer's unbounded queue waits and keeps every one."""
    import itertools
    import time

    from lerobot.datasets import video_utils

    real, calls = video_utils.Image.fromarray, itertools.count()

    def stalling(*args, **kwargs):  # called by the encoder thread once per frame
        if 1 <= next(calls) <= 3:
            time.sleep(0.15)
        return real(*args, **kwargs)

    monkeypatch.setattr(video_utils.Image, "fromarray", stalling)
    _write(tmp_path / "a", [80])
    monkeypatch.undo()
    _assert_frames_match(_episodes(tmp_path / "a"), [80])


def test_episodes_of_one_frame_get_their_image_statistics(tmp_path):
    """LeRobot's streaming encoder computes no image statistics below two frames, and a part with
    such an episode could not be written; the writer fills them in as the encoder thread would."""
    from lerobot.datasets.compute_stats import RunningQuantileStats, auto_downsample_height_width

    _write(tmp_path / "a", [1, 5, 1])
    _assert_frames_match(_episodes(tmp_path / "a"), [1, 5, 1])
    import pandas as pd

    (meta,) = (tmp_path / "a" / "meta" / "episodes").rglob("*.parquet")
    episodes = pd.read_parquet(meta).sort_values("episode_index").to_dict("records")
    for i, length in enumerate([1, 5, 1]):
        expected = RunningQuantileStats()
        for frame in _frames(i, length):
            small = auto_downsample_height_width(frame.transpose(2, 0, 1))
            expected.update(small.transpose(1, 2, 0).reshape(-1, 3))
        mean = np.concatenate([np.ravel(v) for v in episodes[i][f"stats/{CAMERA}/mean"]]).astype(float)
        np.testing.assert_allclose(mean, expected.get_statistics()["mean"] / 255.0, rtol=1e-5)


def test_add_frames_keeps_the_encoders_backlog_bounded(tmp_path, monkeypatch):
    """The back-pressure: with a slow encoder, `add_frames` never lets LeRobot's queue grow past the
    backlog (so the encoder finishes soon after `save_episode` starts waiting, and the queue's
    copies stay few), and every frame still arrives."""
    import time

    from lerobot.datasets import video_utils

    import claw_sim.writer as writer

    monkeypatch.setattr(writer, "ENCODER_BACKLOG_FRAMES", 8)
    real = video_utils.Image.fromarray

    def slow(*args, **kwargs):  # the encoder thread, once per frame
        time.sleep(0.003)
        return real(*args, **kwargs)

    monkeypatch.setattr(video_utils.Image, "fromarray", slow)
    features = {CAMERA: {"dtype": "video", "shape": (32, 48, 3), "names": ["height", "width", "channels"]}}
    dataset = writer.create_dataset("local/w", 10, features, tmp_path / "a", encoder_threads=1)
    backlog, add_frame = [], dataset.add_frame

    def add_and_measure(frame):
        add_frame(frame)
        backlog.append(max(q.qsize() for q in dataset.writer._streaming_encoder._frame_queues.values()))

    dataset.add_frame = add_and_measure
    writer.add_frames(dataset, ({CAMERA: frame, "task": "episode 0"} for frame in _frames(0, 150)))
    dataset.save_episode()
    dataset.finalize()
    monkeypatch.undo()
    assert len(backlog) == 150 and max(backlog) <= 8 + 1
    _assert_frames_match(_episodes(tmp_path / "a"), [150])


def test_offline_writing_keeps_every_frame_across_rotated_files_and_the_merge(tmp_path, monkeypatch):
    """A part whose video rotates into several files and a merge that keeps each part's files load
    back with LeRobot, every frame within the codec's tolerance of what was written."""
    import claw_sim.writer as writer

    monkeypatch.setattr(writer, "PART_VIDEO_FILE_MB", 0.02)  # a few episodes per video file
    lengths_a, lengths_b = [60, 45, 70, 50], [55, 65]
    _write(tmp_path / "a", lengths_a)
    _write(tmp_path / "b", lengths_b, first_episode=len(lengths_a))
    assert len(list((tmp_path / "a" / "videos").rglob("*.mp4"))) >= 2  # the cap rotated the part's file
    writer.merge_parts([tmp_path / "a", tmp_path / "b"], "local/w", tmp_path / "merged")

    files = list((tmp_path / "merged" / "videos").rglob("*.mp4"))
    assert len(files) == len(list((tmp_path / "a").rglob("*.mp4"))) + len(list((tmp_path / "b").rglob("*.mp4")))
    _assert_frames_match(_episodes(tmp_path / "merged"), lengths_a + lengths_b)
    info = json.loads((tmp_path / "merged" / "meta" / "info.json").read_text())
    assert info["total_episodes"] == 6 and info["total_frames"] == sum(lengths_a + lengths_b)


def test_the_embedding_shim_skips_only_datasets_without_image_columns(tmp_path):
    import datasets
    from lerobot.datasets import dataset_writer

    from claw_sim.writer import skip_needless_image_embedding

    skip_needless_image_embedding()
    skip_needless_image_embedding()  # idempotent: one wrapper, not a wrapper of a wrapper
    embed = dataset_writer.embed_images
    assert getattr(embed, "_claw_shim", False)
    plain = datasets.Dataset.from_dict({"x": [1, 2]}, features=datasets.Features({"x": datasets.Value("int64")}))
    assert embed(plain) is plain  # no image column: the map is skipped
    from PIL import Image

    png = tmp_path / "frame.png"
    Image.fromarray(np.zeros((4, 4, 3), dtype=np.uint8)).save(png)
    images = datasets.Dataset.from_dict({"img": [str(png)]}, features=datasets.Features({"img": datasets.Image()}))
    embedded = embed(images)
    assert embedded is not images
    assert embedded.with_format("arrow")[:]["img"][0]["bytes"].as_py()  # bytes embedded, as LeRobot does


@pytest.mark.parametrize(("workers", "cores", "expected"), [
    (1, [0, 1], [[0, 1]]),
    (2, [0, 1], [[0], [1]]),
    (2, [0, 1, 2, 3, 4], [[0, 1], [2, 3]]),
    (3, [0, 1], [[], [], []]),
])  # fmt: skip
def test_workers_get_disjoint_equal_core_shares(workers, cores, expected, monkeypatch):
    import os

    from claw_dataset_tools.convert import conversion

    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(cores))
    assert conversion.worker_core_shares(workers) == expected


def test_writing_leaves_the_calling_thread_at_its_scheduling_policy(tmp_path):
    """SVT-AV1 (LeRobot's default codec) makes the thread that encodes SCHED_FIFO 99 when it may
    (as root). LeRobot's default writer encodes in the calling thread, so a recorder's loop became
    real-time; the streaming encoder encodes in its own short-lived thread and the caller keeps its
    policy."""
    import os

    before = os.sched_getscheduler(0)
    _write(tmp_path / "a", [12, 9])
    assert os.sched_getscheduler(0) == before
