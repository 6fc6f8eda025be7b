"""The finished output: the conversion report, and aggregating finished datasets in order.

The report `meta/claw_conversion_report.json` is built from the journal and written last and
atomically: it is the completion marker of a conversion (or a shard merge). Aggregation puts a
conversion's parts into its root, or a conversion's shards into one dataset (`--merge_from`).
"""

from __future__ import annotations

import json
import os
import shutil
import time
from collections import Counter
from pathlib import Path

from .journal import Journal
from .work import ConversionError, EngineSettings, settings_diff

REPORT_NAME = "claw_conversion_report.json"
REPORT_VERSION = 1


def read_report(root: Path) -> dict | None:
    path = Path(root) / "meta" / REPORT_NAME
    if not path.exists():
        return None
    return json.loads(path.read_text(encoding="utf-8"))


def write_json_atomic(path: Path, payload: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(payload, indent=1, ensure_ascii=False), encoding="utf-8")
    os.replace(tmp, path)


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


def aggregate_parts(part_roots: list[Path], repo_id: str, root: Path) -> None:
    """Merges finished part (or shard) datasets, in the given order, into a new dataset at `root`
    (each part's files kept as they are: claw_sim.writer.merge_parts)."""
    from claw_sim.writer import merge_parts

    merge_parts(part_roots, repo_id, root)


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
            raise ConversionError(f"{shard_root}: made with other settings ({settings_diff(base, other)})")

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
    write_json_atomic(root / "meta" / REPORT_NAME, merged)
    shutil.rmtree(work_dir)
    log(format_summary(merged))
    log(f"report: {root / 'meta' / REPORT_NAME}")
    return merged
