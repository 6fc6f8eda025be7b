"""claw-relabel's unit of work: windows of pairs, each rank's episodes, and the frames a window reads.

A window is consecutive pairs of one episode; the row table and `WindowFrames` read its frames
through LeRobot's decoders. `RelabelError`, the error claw-relabel raises for bad input, lives here
because every relabel module imports this one.

Episode ends: the target index is clamped to the episode's last frame, z_t = LAM(o_t, o_min(t+s, L-1)),
so pairs never cross episodes (the docstring of `relabel.job` says why).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import torch


class RelabelError(ValueError):
    """Bad input to the relabel: the message names the flag or file and the fix."""


@dataclass(frozen=True)
class Window:
    """Pairs t in [start, stop) of one episode; frames `frame_rows[k]` for k in [start, last]."""

    episode: int
    start: int
    stop: int
    length: int  # episode length L

    @property
    def key(self) -> str:
        return f"{self.episode}:{self.start}"


def target_indices(length: int, stride: int) -> np.ndarray:
    """Index of o_{t+s} for every t of an episode of `length` frames, clamped to the last frame."""
    return np.minimum(np.arange(length) + stride, length - 1)


def shard_episodes(episodes: Sequence[int], rank: int, world_size: int) -> list[int]:
    """Episodes of one rank: every world_size-th, so long and short episodes spread evenly."""
    if not 0 <= rank < world_size:
        raise ValueError(f"rank {rank} outside world size {world_size}")
    return list(episodes)[rank::world_size]


def make_windows(lengths: dict[int, int], episodes: Sequence[int], window: int) -> list[Window]:
    """Splits each episode's pairs into windows of at most `window` pairs."""
    out = []
    for ep in episodes:
        n = lengths[ep]
        out.extend(Window(ep, start, min(start + window, n), n) for start in range(0, n, window))
    return out


def read_frame_table(root: Path) -> pd.DataFrame:
    """index / episode_index / frame_index / timestamp (+ action) of every row, in parquet order.

    The order is the one `lerobot.datasets.dataset_tools.add_features` assigns new values in.
    """
    files = sorted((root / "data").glob("*/*.parquet"))
    if not files:
        raise RelabelError(
            f"--dataset.root={root}: no data/*/*.parquet files; is it a LeRobotDataset v3 folder?"
        )
    frames = [pd.read_parquet(f) for f in files]
    return pd.concat(frames, ignore_index=True)


class WindowFrames(torch.utils.data.Dataset):
    """Decodes the frames a window needs (uint8, channels first) with LeRobot's decoders."""

    def __init__(
        self,
        meta,
        camera_key: str,
        windows: list[Window],
        table: pd.DataFrame,
        stride: int,
        video_backend: str | None,
        tolerance_s: float,
    ):
        """`meta` is the dataset's `LeRobotDatasetMetadata` (read here, not kept: workers get plain data)."""
        self.repo_id, self.root, self.camera_key = meta.repo_id, Path(meta.root), camera_key
        self.windows, self.stride = windows, stride
        self.video_backend, self.tolerance_s = video_backend, tolerance_s
        root = self.root
        self.is_video = camera_key in meta.video_keys
        by_episode = table.groupby("episode_index")
        self.timestamps = {
            ep: np.asarray(g.sort_values("frame_index")["timestamp"], dtype=np.float64)
            for ep, g in by_episode
        }
        self.rows = {ep: np.asarray(g.sort_values("frame_index")["index"]) for ep, g in by_episode}
        self.video = {}
        if self.is_video:
            for ep in {w.episode for w in windows}:
                info = meta.episodes[int(ep)]
                self.video[ep] = (
                    root / meta.get_video_file_path(int(ep), camera_key),
                    info[f"videos/{camera_key}/from_timestamp"],
                )
        self._dataset = None  # image datasets: opened lazily in each worker

    def __len__(self) -> int:
        return len(self.windows)

    def frame_range(self, w: Window) -> tuple[int, int]:
        return w.start, int(target_indices(w.length, self.stride)[w.stop - 1])

    def __getitem__(self, i: int) -> dict:
        w = self.windows[i]
        first, last = self.frame_range(w)
        if self.is_video:
            from lerobot.datasets.video_utils import decode_video_frames

            path, offset = self.video[w.episode]
            ts = (offset + self.timestamps[w.episode][first : last + 1]).tolist()
            frames = decode_video_frames(path, ts, self.tolerance_s, self.video_backend, return_uint8=True)
        else:
            if self._dataset is None:
                from lerobot.datasets.lerobot_dataset import LeRobotDataset

                self._dataset = LeRobotDataset(self.repo_id, root=self.root)
            rows = self.rows[w.episode][first : last + 1]
            frames = torch.stack(
                [(self._dataset[int(r)][self.camera_key] * 255).round().to(torch.uint8) for r in rows]
            )
        return {"index": i, "frames": frames}  # (n, 3, H, W) uint8
