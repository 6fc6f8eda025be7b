"""Flag helpers shared by the two converter CLIs."""

from __future__ import annotations

import glob
from pathlib import Path

from .conversion import ConversionError


def output_size(resize: int | None, height: int | None, width: int | None) -> tuple[int, int] | None:
    """(height, width) from --resize or --height/--width; None keeps the native size."""
    if resize is not None and (height is not None or width is not None):
        raise ConversionError("give either --resize or --height/--width, not both")
    if resize is not None:
        if resize < 8:
            raise ConversionError(f"--resize={resize} is too small (at least 8)")
        return (resize, resize)
    if (height is None) != (width is None):
        raise ConversionError("--height and --width go together")
    if height is not None:
        if min(height, width) < 8:
            raise ConversionError(f"--height={height} --width={width}: each must be at least 8")
        return (height, width)
    return None


def expand_merge_from(pattern: str) -> list[Path]:
    paths: list[str] = []
    for piece in (p.strip() for p in pattern.split(",")):
        if piece:
            paths.extend(sorted(glob.glob(piece)) or [piece])
    return [Path(p) for p in paths if Path(p).is_dir()]


def require(value, flag: str):
    if value is None or value == "":
        raise ConversionError(f"{flag} is required")
    return value
