"""Resumable part datasets, shared by `claw-sim-record` (`claw_sim.record`) and `claw-record-env`
(`claw_sim.benchmarks.record_env`).

A recording of `<root>` is written as part datasets `<root>.parts/part-0000`, `part-0001`, ... Each
is created as `part-NNNN.tmp`, finalized, given the recorder's marker file (its record: episodes
and whatever the recorder needs to resume) and renamed, so a part without `.tmp` is finished. When
all episodes are in, the parts are aggregated into `<root>` with LeRobot's `aggregate_datasets`, the
summary is written atomically to `<root>/meta/<marker>` (a marker there means a complete dataset)
and the parts are deleted.

A rerun keeps the finished parts, drops an unfinished one, redoes an interrupted aggregation and, if
it was killed while the parts were being deleted, just finishes deleting them.
"""

from __future__ import annotations

import json
import shutil
import sys
from collections.abc import Callable
from pathlib import Path

CLI_ERRORS = (ValueError, FileExistsError, RuntimeError)


def parts_dir(root: Path) -> Path:
    return root.with_name(root.name + ".parts")


def complete_summary(root: Path, marker: str, episodes: int, tool: str) -> dict | None:
    """The summary of the complete dataset at `root` if there is one with at least `episodes`
    episodes; None where there is nothing to resume from or an interrupted recording of our own.

    Raises ValueError if the complete dataset holds fewer episodes, FileExistsError if `root` exists
    and was not written by `tool` (no parts beside it)."""
    parts = parts_dir(root)
    record = root / "meta" / marker
    if record.exists():
        # The record is written after the aggregation: the dataset is complete. Parts left beside it
        # were being deleted when the process died (some may be gone already); finish that.
        if parts.exists():
            shutil.rmtree(parts)
        summary = json.loads(record.read_text())
        if len(summary["episodes"]) >= episodes:
            print(f"{root} is complete ({len(summary['episodes'])} episodes); nothing to do")
            return summary
        raise ValueError(f"{root} already holds {len(summary['episodes'])} episodes; record more into a new --root")
    if root.exists() and not parts.exists():
        raise FileExistsError(f"--root={root} exists and was not written by {tool}; pick a new folder")
    return None


def start(root: Path, marker: str) -> tuple[Path, list[tuple[Path, dict]]]:
    """Makes `root`'s parts folder ready to record into; returns it and its finished parts with their
    records, in order. Call after `complete_summary` returned None."""
    if root.exists():
        shutil.rmtree(root)  # an interrupted aggregation of our own parts: redo it
    parts = parts_dir(root)
    parts.mkdir(parents=True, exist_ok=True)
    return parts, finished_parts(parts, marker)


def finished_parts(parts: Path, marker: str) -> list[tuple[Path, dict]]:
    done = []
    for part in sorted(parts.glob("part-*")):
        if part.name.endswith(".tmp"):
            shutil.rmtree(part)  # an interrupted part: redone from its first seed
            continue
        record = part / marker
        if record.exists():
            done.append((part, json.loads(record.read_text())))
    return done


def part_root(parts: Path, index: int) -> Path:
    """Where part `index` is written until `finish_part` marks it finished."""
    return parts / f"part-{index:04d}.tmp"


def finish_part(tmp: Path, marker: str, record: dict) -> Path:
    """Marks the finalized part dataset at `tmp` (from `part_root`) finished; returns its final path."""
    (tmp / marker).write_text(json.dumps(record))
    final = tmp.with_name(tmp.name.removesuffix(".tmp"))
    tmp.rename(final)
    return final


def aggregate(root: Path, repo_id: str, part_roots: list[Path], marker: str, summary: dict) -> None:
    """Merges the finished parts into `root`, writes `summary` as its marker and deletes the parts."""
    from .writer import merge_parts

    merge_parts(part_roots, repo_id, root)
    record = root / "meta" / marker
    record.with_suffix(".tmp").write_text(json.dumps(summary, indent=1))
    record.with_suffix(".tmp").replace(record)  # atomic: a record file means a complete dataset
    shutil.rmtree(parts_dir(root))


def run_cli(tool: str, record: Callable, cfg, errors: tuple[type[BaseException], ...] = CLI_ERRORS) -> int:
    """Runs `record(cfg)` for a console script: exit status 2 and `<tool>: error: ...` on `errors`."""
    try:
        record(cfg)
    except errors as err:
        print(f"{tool}: error: {err}", file=sys.stderr)
        return 2
    return 0
