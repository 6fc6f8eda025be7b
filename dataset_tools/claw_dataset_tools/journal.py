"""The conversion's append-only journal of finished parts (`<work_dir>/journal.jsonl`, fsync'd).

Records: one `header` (settings, work-list digest), a `part` per finished part, `part_redo` when a
resume found a part's input clip changed (the part counts as not done from then on), `merge_started`.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from .conversion_errors import ConversionError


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
