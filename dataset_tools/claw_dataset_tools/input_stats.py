"""Each input clip's size and mtime_ns, recorded per part in the journal.

The work-list digest in the journal header covers what the label files and the folder say (ids,
paths, task text, columns, pre-decode skips); it cannot see a clip rewritten in place under the
same name. So every part record also holds `inputs`: path -> [size, mtime_ns] of each clip the part
read, taken before the clip is decoded. On a resume, a journaled part with a clip whose size or
mtime differs now is redone (hashing the bytes instead would read the whole download on every rerun).
"""

from __future__ import annotations

import os

from .work_list import ClipItem


def stat_clip(path: str | None) -> list[int] | None:
    """[size, mtime_ns] of the file at `path`; None when there is no such file."""
    if path is None:
        return None
    try:
        st = os.stat(path)
    except OSError:
        return None
    return [st.st_size, st.st_mtime_ns]


def changed_clips(inputs: dict[str, list[int] | None] | None, items: list[ClipItem]) -> list[tuple]:
    """(path, recorded, now) for each clip of a journaled part whose size or mtime changed since.

    `inputs` is the part record's; None (a journal written before inputs were recorded) checks nothing.
    """
    if inputs is None:
        return []
    changed = []
    for item in items:
        if item.skip_reason is not None:
            continue  # never read by the part writer: the digest covers it
        recorded, now = inputs.get(item.path), stat_clip(item.path)
        if recorded != now:
            changed.append((item.path, recorded, now))
    return changed


def describe_change(recorded: list[int] | None, now: list[int] | None) -> str:
    if recorded is None or now is None:
        return f"{'missing' if recorded is None else 'present'} -> {'missing' if now is None else 'present'}"
    parts = []
    if recorded[0] != now[0]:
        parts.append(f"size {recorded[0]} -> {now[0]} bytes")
    if recorded[1] != now[1]:
        parts.append(f"mtime_ns {recorded[1]} -> {now[1]}")
    return ", ".join(parts)
