"""Whole-clip video decoding for the converters: PyAV decode, frame-count check, resample, resize.

A clip is decoded completely into memory before anything is written, so a truncated or corrupt file
can never become a partial episode. Every failure is a `ClipError` with a stable reason code that
the conversion report groups by.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import numpy as np

# Reason codes of the conversion report (docs/reference/claw-convert-ssv2.md "Bad input" lists them).
EMPTY_FILE = "empty_file"
UNDECODABLE = "undecodable"
TRUNCATED = "truncated"
TOO_LARGE = "too_large"


class ClipError(Exception):
    """A clip that cannot become an episode; `reason` is a report code, the message says why."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


@dataclass(frozen=True)
class VideoProbe:
    """What the container header says about a video, without decoding it."""

    width: int
    height: int
    fps: float
    expected_frames: int | None  # None when the container records neither a frame count nor a duration


def _open(path: Path):
    import av

    if not path.is_file():
        raise ClipError(UNDECODABLE, f"{path}: not a file")
    if path.stat().st_size == 0:
        raise ClipError(EMPTY_FILE, f"{path}: file is empty (0 bytes)")
    try:
        container = av.open(str(path))
    except (av.error.FFmpegError, OSError, ValueError) as exc:
        raise ClipError(UNDECODABLE, f"{path}: cannot open container: {exc}") from exc
    if not container.streams.video:
        container.close()
        raise ClipError(UNDECODABLE, f"{path}: no video stream")
    return container


def _stream_fps(stream) -> float:
    rate = stream.average_rate or stream.guessed_rate or stream.base_rate
    return float(rate) if rate else 0.0


def _expected_frames(container, stream, fps: float) -> int | None:
    # Matroska/webm records no frame count, only a duration; mp4 records both.
    if stream.frames:
        return int(stream.frames)
    duration_s = None
    if stream.duration is not None and stream.time_base is not None:
        duration_s = float(stream.duration * stream.time_base)
    elif container.duration is not None:
        duration_s = container.duration / 1_000_000  # AV_TIME_BASE
    if duration_s is None or fps <= 0:
        return None
    return int(round(duration_s * fps))


def probe_video(path: str | Path) -> VideoProbe:
    """Reads the header of `path`; raises `ClipError` for empty or unreadable files."""
    path = Path(path)
    container = _open(path)
    try:
        stream = container.streams.video[0]
        fps = _stream_fps(stream)
        width, height = stream.codec_context.width, stream.codec_context.height
        if not width or not height:
            raise ClipError(UNDECODABLE, f"{path}: the video stream has no frame size")
        return VideoProbe(width, height, fps, _expected_frames(container, stream, fps))
    finally:
        container.close()


def resample_indices(times_s: np.ndarray, target_fps: float) -> np.ndarray:
    """Source frame index shown at each output tick k / target_fps (sample and hold).

    `times_s` are the decoded frames' presentation times relative to the first frame, sorted.
    The output has one tick per 1/target_fps inside the clip's span [0, last frame's end).
    """
    n = len(times_s)
    if n < 2:
        return np.arange(n)
    step = float(np.median(np.diff(times_s)))
    span = float(times_s[-1]) + (step if step > 0 else 0.0)
    num_out = max(1, int(np.ceil(span * target_fps - 1e-6)))
    ticks = np.arange(num_out) / target_fps
    idx = np.searchsorted(times_s, ticks + 1e-6, side="right") - 1
    return np.clip(idx, 0, n - 1)


def fit_frame(rgb: np.ndarray, size: tuple[int, int] | None, crop: str) -> np.ndarray:
    """An HWC frame at `size` (h, w): "center" crops to its aspect ratio first, "none" squashes. The
    converters and the live `claw_ur5e` camera share it, so a robot frame is framed like a video's."""
    import cv2

    if crop == "center":
        h, w = rgb.shape[:2]
        if size is not None:
            target_aspect = size[1] / size[0]
            if w / h > target_aspect:
                new_w = int(round(h * target_aspect))
                x0 = (w - new_w) // 2
                rgb = rgb[:, x0 : x0 + new_w]
            else:
                new_h = int(round(w / target_aspect))
                y0 = (h - new_h) // 2
                rgb = rgb[y0 : y0 + new_h]
    if size is None or rgb.shape[:2] == tuple(size):
        return np.ascontiguousarray(rgb)
    # INTER_AREA is the anti-aliasing choice for downscaling (the usual case: 240p -> 64 px).
    return cv2.resize(rgb, (size[1], size[0]), interpolation=cv2.INTER_AREA)


def decode_clip(
    path: str | Path,
    size: tuple[int, int] | None = None,
    target_fps: float | None = None,
    crop: str = "none",
    frame_count_tolerance: int = 1,
    max_bytes: int | None = None,
) -> tuple[np.ndarray, VideoProbe]:
    """Decodes the whole clip at `path` into uint8 frames `(T, H, W, 3)`.

    Args:
        size: `(height, width)` of the output frames; None keeps the native size.
        target_fps: output frame rate; frames are picked by presentation time (sample and hold)
            when it differs from the container's. None keeps every decoded frame.
        crop: "none" squashes to `size`; "center" crops to the target aspect ratio first.
        frame_count_tolerance: how many frames the decoded count may differ from the count the
            container header promises before the clip is rejected as truncated.
        max_bytes: reject clips whose decoded frames would exceed this many bytes.

    Returns:
        `(frames, probe)`; `probe` describes the source before resampling.

    Raises:
        ClipError: empty, undecodable or truncated file, or too large.
    """
    import av

    path = Path(path)
    container = _open(path)
    try:
        stream = container.streams.video[0]
        fps = _stream_fps(stream)
        width, height = stream.codec_context.width, stream.codec_context.height
        probe = VideoProbe(width, height, fps, _expected_frames(container, stream, fps))
        if max_bytes is not None and probe.expected_frames:
            out_h, out_w = size if size is not None else (height, width)
            estimate = probe.expected_frames * out_h * out_w * 3
            if target_fps and fps > 0:
                estimate = int(estimate * target_fps / fps)
            if estimate > max_bytes:
                raise ClipError(
                    TOO_LARGE,
                    f"{path}: {probe.expected_frames} frames at {out_h}x{out_w} need about "
                    f"{estimate / 2**20:.0f} MiB in memory (limit {max_bytes / 2**20:.0f} MiB); "
                    "pass a smaller --resize or raise --max_clip_mb",
                )
        frames: list[np.ndarray] = []
        times: list[float] = []
        try:
            for frame in container.decode(stream):
                rgb = frame.to_ndarray(format="rgb24")
                frames.append(fit_frame(rgb, size, crop))
                if frame.pts is not None and frame.time_base is not None:
                    times.append(float(Fraction(frame.pts) * frame.time_base))
        except (av.error.FFmpegError, OSError, ValueError) as exc:
            raise ClipError(
                UNDECODABLE, f"{path}: decoding failed after {len(frames)} frames: {exc}"
            ) from exc
    finally:
        container.close()

    if not frames:
        raise ClipError(UNDECODABLE, f"{path}: no frame could be decoded")
    expected = probe.expected_frames
    if expected is not None and abs(len(frames) - expected) > frame_count_tolerance:
        raise ClipError(
            TRUNCATED,
            f"{path}: decoded {len(frames)} frames but the container promises {expected} "
            f"(tolerance {frame_count_tolerance}); the file is probably truncated",
        )
    clip = np.stack(frames)
    if target_fps is not None and fps > 0 and abs(target_fps - fps) > 1e-3:
        if len(times) == len(frames):
            t = np.asarray(times) - times[0]
        else:  # no timestamps: assume the nominal rate
            t = np.arange(len(frames)) / fps
        clip = clip[resample_indices(t, target_fps)]
    return clip, probe
