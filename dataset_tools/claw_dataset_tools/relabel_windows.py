"""claw-relabel's unit of work: windows of consecutive pairs of one episode, and each rank's episodes.

Episode ends: the target index is clamped to the episode's last frame, z_t = LAM(o_t, o_min(t+s, L-1)),
so pairs never cross episodes (relabel_lib's docstring says why).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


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
