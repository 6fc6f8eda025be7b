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

The pieces: `work` (the work list, the settings, the errors), `part_writer` (one part), `journal`
(the resume record and the kill hook), `report` (the report, aggregation, `--merge_from`). This
module runs a conversion, step by step, and resolves the output frame size and rate.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import os
import shutil
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path

from .journal import Journal, changed_clips, debug_kill, describe_change
from .part_writer import convert_part, init_worker, quiet_libraries, set_progress_sink
from .report import REPORT_NAME, aggregate_parts, build_report, format_summary, read_report, write_json_atomic
from .video_io import ClipError, probe_video
from .work import (
    ClipItem,
    ConversionError,
    EngineSettings,
    PartSpec,
    WorkerDied,
    items_digest,
    settings_diff,
    shard_slice,
)


def run_conversion(all_items: list[ClipItem], settings: EngineSettings, log=print) -> dict:
    """Converts this shard of `all_items` into the LeRobotDataset at `settings.root`; resumable.

    Returns the report (also written to `<root>/meta/claw_conversion_report.json`, or to
    `<work_dir>/claw_conversion_report.json` when nothing could be converted).
    """
    _check_counts(settings)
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
    _check_header(journal, fingerprint, items, work_dir)
    parts_dir = work_dir / "parts"
    chunks = [
        items[i * settings.clips_per_part : (i + 1) * settings.clips_per_part]
        for i in range((len(items) + settings.clips_per_part - 1) // settings.clips_per_part)
    ]
    done = _forget_stale_parts(journal, chunks, parts_dir, log)
    pending = [i for i in range(len(chunks)) if i not in done]
    convert_seconds = _write_parts(settings, chunks, done, pending, parts_dir, journal, log)

    parts = journal.parts()
    ordered = [parts[i] for i in range(len(chunks))]
    report = build_report(settings, fingerprint, ordered, reference, shard=(lo, hi, len(all_items)))
    report["timing"] = {
        "convert_seconds_this_run": round(convert_seconds, 3),
        "parts_this_run": len(pending),
        # Time inside part writers, summed over parts (all runs): clips / busy_seconds is the
        # per-worker throughput without process start-up, the figure to extrapolate from.
        "busy_seconds": round(sum(p.get("seconds", 0.0) for p in ordered), 3),
        # Each spawned worker's start-up (spawn, imports), paid once per worker, outside busy_seconds.
        "worker_startup_seconds": [p["worker_startup_seconds"] for p in ordered if "worker_startup_seconds" in p],
        "worker_cores": [p["worker_cores"] for p in ordered if "worker_cores" in p],
    }
    return _merge_parts(report, ordered, settings, journal, log)


def _check_counts(settings: EngineSettings) -> None:
    if not 0 <= settings.shard_index < settings.num_shards:
        raise ConversionError(
            f"--shard_index={settings.shard_index} must be in [0, --num_shards={settings.num_shards})"
        )
    if settings.clips_per_part < 1 or settings.num_workers < 1:
        raise ConversionError("--clips_per_part and --num_workers must be at least 1")


def _check_root(root: Path, journal: Journal, fingerprint: dict) -> dict | None:
    """Returns the finished report when `root` is already complete; cleans up a half-done merge."""
    if not root.exists():
        return None
    report = read_report(root)
    if report is not None and report.get("status") == "complete":
        if report.get("settings") != fingerprint:
            diff = settings_diff(report.get("settings", {}), fingerprint)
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


def _check_header(journal: Journal, fingerprint: dict, items: list[ClipItem], work_dir: Path) -> None:
    """Starts the journal with its header, or refuses to resume one made with other settings or clips."""
    digest = items_digest(items)
    header = journal.header
    if header is None:
        journal.append(
            {"kind": "header", "fingerprint": fingerprint, "items_sha256": digest, "num_items": len(items)}
        )
        return
    if header["fingerprint"] != fingerprint:
        raise ConversionError(
            f"{work_dir} holds an unfinished conversion made with other settings "
            f"({settings_diff(header['fingerprint'], fingerprint)}); rerun with the same flags, or delete {work_dir} to start over"
        )
    if header["items_sha256"] != digest:
        raise ConversionError(
            f"the input clips changed since the conversion in {work_dir} started "
            f"({header['num_items']} -> {len(items)} clips); restore them, or delete {work_dir} to start over"
        )


def _forget_stale_parts(journal: Journal, chunks: list[list[ClipItem]], parts_dir: Path, log) -> dict:
    """Journals a redo for every part whose input clip changed, deletes unjournaled part folders.

    Returns the parts that stay done: {part index: its journal record}.
    """
    num_parts = len(chunks)
    for i, part in sorted(journal.parts().items()):
        changed = changed_clips(part.get("inputs"), chunks[i]) if i < num_parts else []
        for path, recorded, now in changed:
            log(f"input clip {path} changed since part {i} was written ({describe_change(recorded, now)}); "
                f"redoing part {i}")  # fmt: skip
        if changed:
            journal.append({"kind": "part_redo", "part": i, "changed": [path for path, _, _ in changed]})
    done = journal.parts()
    if parts_dir.exists():
        for leftover in parts_dir.iterdir():
            index = int(leftover.name.split("-")[-1]) if leftover.name.startswith("part-") else -1
            if index not in done:  # not journaled (the run died first) or to be redone (a clip changed)
                shutil.rmtree(leftover) if leftover.is_dir() else leftover.unlink()
    return done


def _part_root(parts_dir: Path, i: int) -> str:
    return str(parts_dir / f"part-{i:06d}")


def _write_parts(
    settings: EngineSettings, chunks: list[list[ClipItem]], done: dict, pending: list[int], parts_dir: Path,
    journal: Journal, log,
) -> float:  # fmt: skip
    """Writes and journals the pending parts, in this process or in workers; returns the seconds taken."""
    from tqdm import tqdm

    spec = PartSpec(
        repo_id=settings.repo_id, camera_key=settings.camera_key, size=settings.size, fps=settings.fps,
        crop=settings.crop, column_features=settings.column_features,
        frame_count_tolerance=settings.frame_count_tolerance, max_clip_bytes=settings.max_clip_mb * 2**20,
        robot_type=settings.robot_type, vcodec=settings.vcodec,
    )  # fmt: skip
    num_parts = len(chunks)
    already = sum(len(chunks[i]) for i in done if i < num_parts)
    if done:
        log(f"resuming: {len(done)} of {num_parts} parts already done, {len(pending)} to go")
    start = time.perf_counter()
    progress = tqdm(
        total=sum(len(c) for c in chunks), initial=already, desc=f"{settings.tool}", unit="clip",
        dynamic_ncols=True,
    )  # fmt: skip
    finished_count = Counter()

    def record(result: dict) -> None:
        finished_count["parts"] += 1
        debug_kill("before_journal", finished_count["parts"])
        journal.append(result)

    jobs = [(i, chunks[i], _part_root(parts_dir, i), spec) for i in pending]
    if settings.num_workers == 1 or len(pending) <= 1:
        _write_in_process(jobs, progress, record)
    else:
        _write_in_workers(jobs, min(settings.num_workers, len(pending)), progress, record, journal, num_parts)
    progress.close()
    return time.perf_counter() - start


def _write_in_process(jobs: list[tuple], progress, record: Callable[[dict], None]) -> None:
    quiet_libraries()
    for job in jobs:
        before = progress.n
        set_progress_sink(_LocalProgress(progress))
        try:
            result = convert_part(*job)
        finally:
            set_progress_sink(None)
        progress.n = before + len(job[1])
        progress.refresh()
        record(result)


def _write_in_workers(
    jobs: list[tuple], max_workers: int, progress, record: Callable[[dict], None], journal: Journal,
    num_parts: int,
) -> None:  # fmt: skip
    """One spawned process per part writer; each ticks the bar through a queue, one tick per clip."""
    ctx = mp.get_context("spawn")
    queue = ctx.SimpleQueue()
    cores_queue = ctx.SimpleQueue()
    for cores in worker_core_shares(max_workers):
        cores_queue.put(cores)
    with cf.ProcessPoolExecutor(
        max_workers=max_workers, mp_context=ctx, initializer=init_worker,
        initargs=(queue, cores_queue, time.time()),
    ) as pool:
        futures = {pool.submit(convert_part, *job): job[0] for job in jobs}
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


def worker_core_shares(num_workers: int) -> list[list[int]]:
    """The cores each worker is pinned to: an equal, disjoint share of this process's cores, so each
    worker's encoder runs with as many threads as it has cores (claw_sim.writer). With more workers
    than cores nobody is pinned (an empty share) and each encodes with one thread."""
    try:
        cores = sorted(os.sched_getaffinity(0))
    except AttributeError:  # not Linux: no pinning
        return [[] for _ in range(num_workers)]
    if num_workers > len(cores):
        return [[] for _ in range(num_workers)]
    share = len(cores) // num_workers
    return [cores[i * share : (i + 1) * share] for i in range(num_workers)]


def _merge_parts(report: dict, parts: list[dict], settings: EngineSettings, journal: Journal, log) -> dict:
    """Aggregates the parts with episodes into `root` and writes the report last (its completion marker).

    With no episode at all nothing is merged: the report, status `empty`, goes to the work folder.
    """
    root = Path(settings.root)
    work_dir = settings.resolved_work_dir()
    with_episodes = [i for i, part in enumerate(parts) if part["episodes"]]
    if not with_episodes:
        report["status"] = "empty"
        write_json_atomic(work_dir / REPORT_NAME, report)
        log(format_summary(report))
        log(f"nothing usable was written; report: {work_dir / REPORT_NAME}")
        return report

    journal.append({"kind": "merge_started"})
    merge_start = time.perf_counter()
    aggregate_parts([Path(_part_root(work_dir / "parts", i)) for i in with_episodes], settings.repo_id, root)
    report["timing"]["merge_seconds"] = round(time.perf_counter() - merge_start, 3)
    debug_kill("before_report", 0)
    report["status"] = "complete"
    write_json_atomic(root / "meta" / REPORT_NAME, report)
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
