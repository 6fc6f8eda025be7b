"""What a resume relies on: the journal of finished parts, each part's input clip stats, the kill hook.

The journal is append-only (`<work_dir>/journal.jsonl`, fsync'd). Records: one `header` (settings,
work-list digest), a `part` per finished part, `part_redo` when a resume found a part's input clip
changed (the part counts as not done from then on), `merge_started`.

Input clip stats: the work-list digest in the journal header covers what the label files and the
folder say (ids, paths, task text, columns, pre-decode skips); it cannot see a clip rewritten in
place under the same name. So every part record also holds `inputs`: path -> [size, mtime_ns] of
each clip the part read, taken before the clip is decoded. On a resume, a journaled part with a clip
whose size or mtime differs now is redone (hashing the bytes instead would read the whole download
on every rerun).

The kill hook (env `CLAW_CONVERT_DEBUG_KILL`) lets the tests SIGKILL a run at the moments the
journal must survive.
"""

from __future__ import annotations

import json
import os
import signal
import sys
from pathlib import Path

from .work import ClipItem, ConversionError

DEBUG_KILL_ENV = "CLAW_CONVERT_DEBUG_KILL"


class Journal:
    """Append-only JSON-lines record of finished parts; a torn last line (kill mid-write) is ignored."""

    def __init__(self, path: Path):
        self.path = path
        self.records: list[dict] = []
        if path.exists():
            lines = path.read_text(encoding="utf-8").splitlines()
            for i, line in enumerate(lines):
                try:
                    self.records.append(json.loads(line))
                except json.JSONDecodeError as exc:
                    if i != len(lines) - 1:
                        raise ConversionError(
                            f"{path}: line {i + 1} is corrupt; delete {path.parent} to start over"
                        ) from exc

    @property
    def header(self) -> dict | None:
        return next((r for r in self.records if r.get("kind") == "header"), None)

    def parts(self) -> dict[int, dict]:
        """The finished parts: the last `part` record of each index, unless a `part_redo` came after it."""
        done: dict[int, dict] = {}
        for r in self.records:
            if r.get("kind") == "part":
                done[r["part"]] = r
            elif r.get("kind") == "part_redo":
                done.pop(r["part"], None)
        return done

    def has(self, kind: str) -> bool:
        return any(r.get("kind") == kind for r in self.records)

    def append(self, record: dict) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path, "a", encoding="utf-8") as f:
            # A kill can tear the last line; start on a fresh line so the record after it stays whole.
            if self.path.stat().st_size and not self.path.read_bytes().endswith(b"\n"):
                f.write("\n")
            f.write(json.dumps(record, ensure_ascii=False) + "\n")
            f.flush()
            os.fsync(f.fileno())
        self.records.append(record)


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


def debug_kill(event: str, count: int) -> None:
    """SIGKILL this process at a named moment, e.g. CLAW_CONVERT_DEBUG_KILL=after_episodes=5.

    Events: after_episodes=N (N-th episode saved in this process, part still open),
    before_journal=K (K-th part finalized on disk but not yet journaled), before_report (after the
    merge, before the report is written).
    """
    spec = os.environ.get(DEBUG_KILL_ENV)
    if not spec:
        return
    name, _, value = spec.partition("=")
    if name == event and (not value or int(value) == count):
        sys.stdout.flush()
        sys.stderr.flush()
        os.kill(os.getpid(), signal.SIGKILL)
