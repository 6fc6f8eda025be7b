"""The conversion report `meta/claw_conversion_report.json`: built from the journal, read, written.

Written last and atomically, it is the completion marker of a conversion (or a shard merge).
"""

from __future__ import annotations

import json
import os
import time
from collections import Counter
from pathlib import Path

from .engine_settings import EngineSettings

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
