"""The output frame size and rate of a conversion: filled in from the clips, checked against the encoder."""

from __future__ import annotations

from .conversion_errors import ConversionError
from .video_io import ClipError, probe_video
from .work_list import ClipItem


def resolve_geometry(items: list[ClipItem], size, fps) -> tuple[tuple[int, int], int, str | None]:
    """Fills in a missing size / fps from the first readable clip of the whole (unsharded) list.

    Every shard sees the same list, so every shard resolves the same values.
    """
    if size is not None and fps is not None:
        return tuple(size), int(fps), None
    for item in items:
        if item.skip_reason is not None:
            continue
        try:
            probe = probe_video(item.path)
        except ClipError:
            continue
        if probe.fps <= 0 and fps is None:
            raise ConversionError(f"{item.path}: the container has no frame rate; pass --fps")
        return (
            tuple(size) if size is not None else (probe.height, probe.width),
            int(fps) if fps is not None else max(1, int(round(probe.fps))),
            item.key,
        )
    raise ConversionError("no readable video among the inputs, so there is nothing to convert")


def check_encodable(size: tuple[int, int], vcodec: str | None) -> None:
    """Refuses frame sizes the encoder cannot take, before any work starts.

    SVT-AV1 (LeRobot's default) dies with SIGFPE on narrow frames (measured with PyAV 15.1: 24x24 and
    32x24 crash, 24x32 and 28x28 work), which would kill a run without a message; other codecs with
    yuv420p need even sides.
    """
    height, width = size
    if vcodec in (None, "libsvtav1"):
        if min(height, width) < 32:
            raise ConversionError(
                f"output size {height}x{width} is too small for the AV1 encoder (SVT-AV1 needs at least 32x32); "
                "pass a larger --resize, or --vcodec=h264"
            )
    elif height % 2 or width % 2 or min(height, width) < 8:
        raise ConversionError(f"output size {height}x{width}: --vcodec={vcodec} needs even sides of at least 8")
