"""The one conversion engine behind `claw-convert-ssv2` and `claw-convert-videos`.

A front-end turns its input into a sorted list of `ClipItem`s (one per clip, bad ones pre-marked
as skips). The engine then:

1. takes this machine's shard (a contiguous slice of the sorted list, so merged shards keep the
   single-machine episode order);
2. cuts the shard into numbered parts of `clips_per_part` clips; each part is its own small
   LeRobotDataset written with LeRobot's writer and finalized, then recorded in an append-only
   journal (`<work_dir>/journal.jsonl`, fsync'd). LeRobot's writer is not transactional, so a part
   that is on disk but not in the journal is deleted and redone on the next run: a kill at any
   moment loses at most the parts in flight, and no clip is ever written twice;
3. converts parts in parallel (`num_workers` processes, each a complete decode + encode + write
   pipeline: LeRobot's per-episode writer cost, not decoding, is the bottleneck, so one writer
   would cap the speed at one core);
4. aggregates the finished parts in part order into `root` with
   `lerobot.datasets.aggregate.aggregate_datasets`, writes `meta/claw_conversion_report.json`
   last (it is the completion marker), and removes the work folder.
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import json
import multiprocessing as mp
import os
import shutil
import signal
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .video_io import ClipError, decode_clip, probe_video

REPORT_NAME = "claw_conversion_report.json"
REPORT_VERSION = 1
DEBUG_KILL_ENV = "CLAW_CONVERT_DEBUG_KILL"

# Skip reasons produced by the front-ends (video_io adds empty_file / undecodable / truncated / too_large).
MISSING_VIDEO = "missing_video"
MISSING_LABEL = "missing_label"
UNSAFE_ID = "unsafe_id"
BAD_ENTRY = "bad_entry"
DUPLICATE_ID = "duplicate_id"


class ConversionError(Exception):
    """A problem with the command line or the output folder; the message names the flag/file and the fix."""


class WorkerDied(Exception):
    """A part writer process died (killed, out of memory); the journaled parts are safe, rerun to resume."""


@dataclass
class ClipItem:
    """One clip of the work list. `columns` are constant per-episode values written on every frame."""

    key: str
    path: str | None
    task: str
    columns: dict[str, Any] = field(default_factory=dict)
    skip_reason: str | None = None
    skip_detail: str = ""


@dataclass
class EngineSettings:
    """Everything the engine needs; `fingerprint()` is what a resume or a merge must agree on."""

    tool: str
    repo_id: str
    root: Path
    camera_key: str
    size: tuple[int, int] | None  # (height, width); None: take the first readable clip's size
    fps: int | None  # None: take the first readable clip's rate
    crop: str
    column_features: dict[str, dict]
    source: dict[str, Any]  # front-end settings that shape the work list (dirs, split, ...)
    clips_per_part: int = 500
    num_workers: int = 1
    shard_index: int = 0
    num_shards: int = 1
    frame_count_tolerance: int = 1
    max_clip_mb: int = 4096
    work_dir: Path | None = None
    keep_parts: bool = False
    robot_type: str | None = None
    vcodec: str | None = None
    report_extra: dict[str, Any] = field(default_factory=dict)  # copied into the report, not fingerprinted

    def resolved_work_dir(self) -> Path:
        return Path(self.work_dir) if self.work_dir else Path(f"{self.root}.parts")

    def fingerprint(self) -> dict[str, Any]:
        return {
            "tool": self.tool,
            "repo_id": self.repo_id,
            "camera_key": self.camera_key,
            "size": list(self.size) if self.size else None,
            "fps": self.fps,
            "crop": self.crop,
            "columns": sorted(self.column_features),
            "source": self.source,
            "clips_per_part": self.clips_per_part,
            "frame_count_tolerance": self.frame_count_tolerance,
            "vcodec": self.vcodec,
            "robot_type": self.robot_type,
            "shard_index": self.shard_index,
            "num_shards": self.num_shards,
        }


@dataclass
class PartSpec:
    """What a worker needs to write one part (picklable)."""

    repo_id: str
    camera_key: str
    size: tuple[int, int]
    fps: int
    crop: str
    column_features: dict[str, dict]
    frame_count_tolerance: int
    max_clip_bytes: int
    robot_type: str | None
    vcodec: str | None


# ----------------------------------------------------------------------------- ordering and shards


def sort_key(key: str) -> tuple:
    """SSv2 ids are integers: order them numerically, everything else by text after them."""
    return (0, int(key), "") if key.isascii() and key.isdigit() else (1, 0, key)


def shard_slice(num_items: int, shard_index: int, num_shards: int) -> tuple[int, int]:
    """Contiguous, deterministic slice [lo, hi) of shard `shard_index` out of `num_shards`."""
    return num_items * shard_index // num_shards, num_items * (shard_index + 1) // num_shards


def items_digest(items: list[ClipItem]) -> str:
    h = hashlib.sha256()
    for it in items:
        h.update(json.dumps([it.key, it.path, it.task, it.columns, it.skip_reason], sort_keys=True).encode())
    return h.hexdigest()


# ----------------------------------------------------------------------------- debug kill hook


_episode_count = 0


def _debug_kill(event: str, count: int) -> None:
    """Test hook: SIGKILL this process at a named moment, e.g. CLAW_CONVERT_DEBUG_KILL=after_episodes=5.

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


# ----------------------------------------------------------------------------- one part


_progress_queue = None


def _init_worker(queue) -> None:
    global _progress_queue
    _progress_queue = queue
    _quiet_libraries()


def _quiet_libraries() -> None:
    import logging

    import datasets

    datasets.utils.logging.disable_progress_bar()
    datasets.utils.logging.set_verbosity_error()
    logging.getLogger("lerobot").setLevel(logging.WARNING)


def convert_part(part_index: int, items: list[ClipItem], part_root: str, spec: PartSpec) -> dict:
    """Writes the clips of one part into a fresh LeRobotDataset at `part_root`; returns its journal record.

    A clip is decoded completely before its first frame is added, so a decode failure leaves no trace
    in the dataset. A part where every clip was skipped leaves no folder behind.
    """
    global _episode_count
    started = time.perf_counter()
    root = Path(part_root)
    if root.exists():
        shutil.rmtree(root)
    features = {
        spec.camera_key: {
            "dtype": "video",
            "shape": (*spec.size, 3),
            "names": ["height", "width", "channels"],
        },
        **spec.column_features,
    }
    dataset = None
    episodes, skipped = [], []
    max_bytes = spec.max_clip_bytes
    for item in items:
        if item.skip_reason is not None:
            skipped.append(_skip_record(item, item.skip_reason, item.skip_detail))
            _report_progress()
            continue
        try:
            frames, probe = decode_clip(
                item.path, size=spec.size, target_fps=spec.fps, crop=spec.crop,
                frame_count_tolerance=spec.frame_count_tolerance, max_bytes=max_bytes,
            )  # fmt: skip
        except ClipError as exc:
            skipped.append(_skip_record(item, exc.reason, str(exc)))
            _report_progress()
            continue
        if dataset is None:
            dataset = _create_dataset(root, features, spec)
        values = {
            name: (
                value
                if spec.column_features[name]["dtype"] == "string"
                else np.array([value], dtype=np.int64)
            )
            for name, value in item.columns.items()
        }
        for frame in frames:
            dataset.add_frame({spec.camera_key: frame, "task": item.task, **values})
        dataset.save_episode()
        episodes.append(
            {
                "key": item.key,
                "task": item.task,
                "frames": int(len(frames)),
                "source_frames": probe.expected_frames,
                "source_fps": round(probe.fps, 3),
                "source_size": [probe.height, probe.width],
            }
        )
        _episode_count += 1
        _debug_kill("after_episodes", _episode_count)
        _report_progress()
    if dataset is not None:
        dataset.finalize()
    seconds = round(time.perf_counter() - started, 3)
    return {"kind": "part", "part": part_index, "episodes": episodes, "skipped": skipped, "seconds": seconds}


def _create_dataset(root: Path, features: dict, spec: PartSpec):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    kwargs = {}
    if spec.vcodec:
        from lerobot.configs.video import RGBEncoderConfig

        kwargs["rgb_encoder"] = RGBEncoderConfig(vcodec=spec.vcodec)
    # Non-streaming encoding on purpose: the streaming encoder drops frames when its queue is full,
    # which an offline converter feeding frames faster than real time would hit.
    return LeRobotDataset.create(
        repo_id=spec.repo_id, fps=spec.fps, features=features, root=root, robot_type=spec.robot_type,
        use_videos=True, **kwargs,
    )  # fmt: skip


def _skip_record(item: ClipItem, reason: str, detail: str) -> dict:
    return {"key": item.key, "path": item.path, "reason": reason, "detail": detail}


def _report_progress() -> None:
    if _progress_queue is not None:
        _progress_queue.put(1)


# ----------------------------------------------------------------------------- journal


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
        return {r["part"]: r for r in self.records if r.get("kind") == "part"}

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


# ----------------------------------------------------------------------------- run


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


def read_report(root: Path) -> dict | None:
    path = Path(root) / "meta" / REPORT_NAME
    if not path.exists():
        return None
    return json.loads(path.read_text(encoding="utf-8"))


def _write_json_atomic(path: Path, payload: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(payload, indent=1, ensure_ascii=False), encoding="utf-8")
    os.replace(tmp, path)


def _check_root(root: Path, journal: Journal, fingerprint: dict) -> dict | None:
    """Returns the finished report when `root` is already complete; cleans up a half-done merge."""
    if not root.exists():
        return None
    report = read_report(root)
    if report is not None and report.get("status") == "complete":
        if report.get("settings") != fingerprint:
            diff = _diff(report.get("settings", {}), fingerprint)
            raise ConversionError(
                f"--root={root} already holds a finished conversion made with other settings ({diff}); "
                "pick another --root or delete it"
            )
        return report
    if journal.has("merge_started"):
        shutil.rmtree(root)  # our own merge was interrupted: redo it from the parts
        return None
    raise ConversionError(
        f"--root={root} exists and is not an unfinished conversion of this tool; pick a new --root "
        "(LeRobot writes a dataset into a folder that does not exist yet)"
    )


def _diff(old: dict, new: dict) -> str:
    keys = sorted(set(old) | set(new))
    return ", ".join(f"{k}: {old.get(k)!r} -> {new.get(k)!r}" for k in keys if old.get(k) != new.get(k))


def run_conversion(all_items: list[ClipItem], settings: EngineSettings, log=print) -> dict:
    """Converts this shard of `all_items` into the LeRobotDataset at `settings.root`; resumable.

    Returns the report (also written to `<root>/meta/claw_conversion_report.json`, or to
    `<work_dir>/claw_conversion_report.json` when nothing could be converted).
    """
    from tqdm import tqdm

    if not 0 <= settings.shard_index < settings.num_shards:
        raise ConversionError(
            f"--shard_index={settings.shard_index} must be in [0, --num_shards={settings.num_shards})"
        )
    if settings.clips_per_part < 1 or settings.num_workers < 1:
        raise ConversionError("--clips_per_part and --num_workers must be at least 1")
    root = Path(settings.root)
    work_dir = settings.resolved_work_dir()
    journal = Journal(work_dir / "journal.jsonl")

    size, fps, reference = resolve_geometry(all_items, settings.size, settings.fps)
    check_encodable(size, settings.vcodec)
    settings.size, settings.fps = size, fps
    fingerprint = settings.fingerprint()

    finished = _check_root(root, journal, fingerprint)
    if finished is not None:
        log(f"{root} is already complete; nothing to do.")
        if work_dir.exists() and not settings.keep_parts:
            shutil.rmtree(work_dir)
        return finished

    lo, hi = shard_slice(len(all_items), settings.shard_index, settings.num_shards)
    items = all_items[lo:hi]
    digest = items_digest(items)
    header = journal.header
    if header is None:
        journal.append(
            {"kind": "header", "fingerprint": fingerprint, "items_sha256": digest, "num_items": len(items)}
        )
    else:
        if header["fingerprint"] != fingerprint:
            raise ConversionError(
                f"{work_dir} holds an unfinished conversion made with other settings "
                f"({_diff(header['fingerprint'], fingerprint)}); rerun with the same flags, or delete {work_dir} to start over"
            )
        if header["items_sha256"] != digest:
            raise ConversionError(
                f"the input clips changed since the conversion in {work_dir} started "
                f"({header['num_items']} -> {len(items)} clips); restore them, or delete {work_dir} to start over"
            )

    parts_dir = work_dir / "parts"
    num_parts = (len(items) + settings.clips_per_part - 1) // settings.clips_per_part
    chunks = [
        items[i * settings.clips_per_part : (i + 1) * settings.clips_per_part] for i in range(num_parts)
    ]
    done = journal.parts()
    if parts_dir.exists():
        for leftover in parts_dir.iterdir():
            index = int(leftover.name.split("-")[-1]) if leftover.name.startswith("part-") else -1
            if index not in done:  # written by a run that died before journaling it
                shutil.rmtree(leftover) if leftover.is_dir() else leftover.unlink()
    pending = [i for i in range(num_parts) if i not in done]
    spec = PartSpec(
        repo_id=settings.repo_id, camera_key=settings.camera_key, size=size, fps=fps, crop=settings.crop,
        column_features=settings.column_features, frame_count_tolerance=settings.frame_count_tolerance,
        max_clip_bytes=settings.max_clip_mb * 2**20, robot_type=settings.robot_type, vcodec=settings.vcodec,
    )  # fmt: skip
    already = sum(len(chunks[i]) for i in done if i < num_parts)
    if done:
        log(f"resuming: {len(done)} of {num_parts} parts already done, {len(pending)} to go")
    start = time.perf_counter()
    progress = tqdm(
        total=len(items), initial=already, desc=f"{settings.tool}", unit="clip", dynamic_ncols=True
    )
    finished_count = Counter()

    def record(result: dict) -> None:
        finished_count["parts"] += 1
        _debug_kill("before_journal", finished_count["parts"])
        journal.append(result)

    part_root = lambda i: str(parts_dir / f"part-{i:06d}")  # noqa: E731
    if settings.num_workers == 1 or len(pending) <= 1:
        global _progress_queue
        _quiet_libraries()
        for i in pending:
            before = progress.n
            _progress_queue = _LocalProgress(progress)
            try:
                result = convert_part(i, chunks[i], part_root(i), spec)
            finally:
                _progress_queue = None
            progress.n = before + len(chunks[i])
            progress.refresh()
            record(result)
    else:
        ctx = mp.get_context("spawn")
        queue = ctx.SimpleQueue()
        with cf.ProcessPoolExecutor(
            max_workers=min(settings.num_workers, len(pending)),
            mp_context=ctx,
            initializer=_init_worker,
            initargs=(queue,),
        ) as pool:
            futures = {pool.submit(convert_part, i, chunks[i], part_root(i), spec): i for i in pending}
            not_done = set(futures)
            while not_done:
                finished, not_done = cf.wait(not_done, timeout=0.5, return_when=cf.FIRST_COMPLETED)
                while not queue.empty():
                    queue.get()
                    progress.update(1)
                for fut in finished:
                    try:
                        result = fut.result()
                    except cf.process.BrokenProcessPool as exc:
                        done_now = len(journal.parts())
                        raise WorkerDied(
                            f"a worker process died (killed or out of memory?) while writing part {futures[fut]}; "
                            f"{done_now} of {num_parts} parts are journaled and kept. Rerun the same command to resume"
                        ) from exc
                    record(result)
            while not queue.empty():
                queue.get()
                progress.update(1)
    progress.close()
    convert_seconds = time.perf_counter() - start

    parts = journal.parts()
    ordered = [parts[i] for i in range(num_parts)]
    report = build_report(settings, fingerprint, ordered, reference, shard=(lo, hi, len(all_items)))
    report["timing"] = {
        "convert_seconds_this_run": round(convert_seconds, 3),
        "parts_this_run": len(pending),
        # Time inside part writers, summed over parts (all runs): clips / busy_seconds is the
        # per-worker throughput without process start-up, the figure to extrapolate from.
        "busy_seconds": round(sum(p.get("seconds", 0.0) for p in ordered), 3),
    }
    with_episodes = [i for i in range(num_parts) if parts[i]["episodes"]]
    if not with_episodes:
        report["status"] = "empty"
        _write_json_atomic(work_dir / REPORT_NAME, report)
        log(format_summary(report))
        log(f"nothing usable was written; report: {work_dir / REPORT_NAME}")
        return report

    journal.append({"kind": "merge_started"})
    merge_start = time.perf_counter()
    aggregate_parts([Path(part_root(i)) for i in with_episodes], settings.repo_id, root)
    report["timing"]["merge_seconds"] = round(time.perf_counter() - merge_start, 3)
    _debug_kill("before_report", 0)
    report["status"] = "complete"
    _write_json_atomic(root / "meta" / REPORT_NAME, report)
    if not settings.keep_parts:
        shutil.rmtree(work_dir)
    log(format_summary(report))
    log(f"report: {root / 'meta' / REPORT_NAME}")
    return report


class _LocalProgress:
    """Queue stand-in for the in-process path: ticks the bar directly."""

    def __init__(self, bar):
        self.bar = bar

    def put(self, n: int) -> None:
        self.bar.update(n)


def aggregate_parts(part_roots: list[Path], repo_id: str, root: Path) -> None:
    """Merges finished part (or shard) datasets, in the given order, into a new dataset at `root`."""
    from lerobot.datasets.aggregate import aggregate_datasets

    aggregate_datasets(
        repo_ids=[repo_id] * len(part_roots), aggr_repo_id=repo_id, roots=list(part_roots), aggr_root=root
    )


# ----------------------------------------------------------------------------- report


def build_report(
    settings: EngineSettings, fingerprint: dict, parts: list[dict], reference: str | None, shard
) -> dict:
    """The report: counts, skips grouped by reason, and the episode index -> clip mapping."""
    episodes, skipped = [], []
    for part in parts:
        for ep in part["episodes"]:
            episodes.append({"episode_index": len(episodes), **ep})
        skipped.extend(part["skipped"])
    lo, hi, total = shard
    return {
        "report_version": REPORT_VERSION,
        "tool": settings.tool,
        "status": "in_progress",
        "repo_id": settings.repo_id,
        "root": str(settings.root),
        "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "settings": fingerprint,
        "geometry_from": reference,
        "shard": {
            "index": settings.shard_index,
            "num_shards": settings.num_shards,
            "items": [lo, hi],
            "total_items": total,
        },
        "counts": {
            "items": sum(len(p["episodes"]) + len(p["skipped"]) for p in parts),
            "converted": len(episodes),
            "skipped": len(skipped),
            "frames": sum(e["frames"] for e in episodes),
        },
        "skipped_by_reason": dict(sorted(Counter(s["reason"] for s in skipped).items())),
        "skipped": skipped,
        "episodes": episodes,
        "extra": settings.report_extra,
    }


def format_summary(report: dict) -> str:
    c = report["counts"]
    lines = [
        f"{report['tool']}: converted {c['converted']} of {c['items']} clips ({c['frames']} frames), skipped {c['skipped']}"
    ]
    for reason, n in report["skipped_by_reason"].items():
        examples = [s for s in report["skipped"] if s["reason"] == reason][:3]
        lines.append(f"  skipped {n} x {reason}: " + "; ".join(s["detail"] or s["key"] for s in examples))
    return "\n".join(lines)


# ----------------------------------------------------------------------------- shard merge


def _merge_comparable(fingerprint: dict) -> dict:
    """The settings shards must share; input folders may be mounted at other paths on other machines."""
    out = {k: v for k, v in fingerprint.items() if k not in ("shard_index", "repo_id")}
    out["source"] = {
        k: v for k, v in fingerprint.get("source", {}).items() if not k.endswith(("_dir", "_file"))
    }
    return out


def merge_shards(shard_roots: list[Path], repo_id: str, root: Path, log=print) -> dict:
    """Merges the finished shard datasets of one conversion into `root`; checks they fit together.

    Every shard must be complete, made with the same settings, and the shard indices must cover
    0..num_shards-1 exactly once. Shards are merged in shard order, so the result has the same
    episode order as a single-machine run.
    """
    if not shard_roots:
        raise ConversionError("--merge_from matched no folder")
    reports = []
    for shard_root in shard_roots:
        report = read_report(shard_root)
        if report is None or report.get("status") != "complete":
            raise ConversionError(
                f"{shard_root}: no finished conversion report ({Path(shard_root) / 'meta' / REPORT_NAME}); "
                "rerun that shard's command until it completes"
            )
        reports.append(report)
    reports_by_shard = sorted(zip(reports, shard_roots, strict=True), key=lambda rs: rs[0]["shard"]["index"])
    base = _merge_comparable(reports_by_shard[0][0]["settings"])
    num_shards = reports_by_shard[0][0]["shard"]["num_shards"]
    indices = [r["shard"]["index"] for r, _ in reports_by_shard]
    if indices != list(range(num_shards)):
        missing = sorted(set(range(num_shards)) - set(indices))
        raise ConversionError(
            f"shards {indices} given, expected 0..{num_shards - 1} once each (missing {missing})"
        )
    for report, shard_root in reports_by_shard:
        other = _merge_comparable(report["settings"])
        if other != base:
            raise ConversionError(f"{shard_root}: made with other settings ({_diff(base, other)})")

    work_dir = Path(f"{root}.parts")
    journal = Journal(work_dir / "journal.jsonl")
    if root.exists():
        existing = read_report(root)
        if (
            existing is not None
            and existing.get("status") == "complete"
            and existing.get("merged_from") == [str(s) for _, s in reports_by_shard]
        ):
            log(f"{root} is already merged; nothing to do.")
            return existing
        if not journal.has("merge_started"):
            raise ConversionError(f"--root={root} exists; pick a new --root for the merged dataset")
        shutil.rmtree(root)
    journal.append({"kind": "merge_started"})
    start = time.perf_counter()
    aggregate_parts([s for _, s in reports_by_shard], repo_id, root)
    episodes, skipped = [], []
    for report, _ in reports_by_shard:
        for ep in report["episodes"]:
            episodes.append({**ep, "episode_index": len(episodes)})
        skipped.extend(report["skipped"])
    first = reports_by_shard[0][0]
    merged = {
        **{k: first[k] for k in ("report_version", "tool", "geometry_from")},
        "status": "complete",
        "repo_id": repo_id,
        "root": str(root),
        "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "settings": {**first["settings"], "shard_index": None, "repo_id": repo_id},
        "shard": {"index": None, "num_shards": num_shards, "total_items": first["shard"]["total_items"]},
        "merged_from": [str(s) for _, s in reports_by_shard],
        "counts": {
            "items": sum(r["counts"]["items"] for r, _ in reports_by_shard),
            "converted": len(episodes),
            "skipped": len(skipped),
            "frames": sum(e["frames"] for e in episodes),
        },
        "skipped_by_reason": dict(sorted(Counter(s["reason"] for s in skipped).items())),
        "skipped": skipped,
        "episodes": episodes,
        "timing": {"merge_seconds": round(time.perf_counter() - start, 3)},
    }
    merged["extra"] = first.get("extra", {})
    _write_json_atomic(root / "meta" / REPORT_NAME, merged)
    shutil.rmtree(work_dir)
    log(format_summary(merged))
    log(f"report: {root / 'meta' / REPORT_NAME}")
    return merged
