"""What every report writer shares: the atomic report.json / report.md pair, the provenance block that
docs/results.md is generated from (tools/results_page.py), and the summary of an input dataset."""

import json
import os
import platform
import subprocess
import sys
from datetime import UTC, datetime
from pathlib import Path
from typing import Any


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(["git", *args], cwd=Path(__file__).resolve().parent, capture_output=True,
                             text=True, timeout=10, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip()


def machine() -> str:
    """CPU model and core count (and the CUDA device, when torch is already loaded and sees one)."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    text = f"{cpu}, {os.cpu_count()} cores"
    torch = sys.modules.get("torch")
    if torch is not None and torch.cuda.is_available():
        text += f", {torch.cuda.get_device_name(0)}"
    return text


def provenance(argv: list[str] | None = None) -> dict[str, Any]:
    """The command line, the code's commit (and whether the work tree had changes), the machine and the date."""
    argv = list(sys.argv if argv is None else argv)
    command = " ".join([Path(argv[0]).name, *argv[1:]]) if argv else ""
    status = _git("status", "--porcelain", "--untracked-files=no")
    return {"command": command, "commit": _git("rev-parse", "HEAD") or "unknown",
            "dirty": bool(status) if status is not None else None, "machine": machine(),
            "date": datetime.now(UTC).isoformat(timespec="seconds")}


def write_report_files(report: dict[str, Any], output_dir: Path, render) -> tuple[Path, Path]:
    """Writes report.json and report.md (`render(report)`) into `output_dir`, each through a temporary
    file and a rename, so a reader never sees half a report; returns both paths."""
    output_dir = Path(output_dir)
    js, md = output_dir / "report.json", output_dir / "report.md"
    for path, text in ((js, json.dumps(report, indent=2)), (md, render(report))):
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(text)
        tmp.replace(path)
    return js, md


def dataset_summary(root: Path) -> dict[str, Any]:
    """Episodes, frames and seeds of a claw-record-env dataset (from its meta files)."""
    info = json.loads((Path(root) / "meta" / "info.json").read_text())
    out: dict[str, Any] = {"episodes": info.get("total_episodes"), "frames": info.get("total_frames"), "root": str(root)}
    marker = Path(root) / "meta" / "claw_record_env.json"
    if marker.is_file():
        seeds = [ep.get("seed") for ep in json.loads(marker.read_text()).get("episodes", []) if isinstance(ep, dict)]
        seeds = [s for s in seeds if isinstance(s, int)]
        if seeds:
            out["seeds"] = f"{min(seeds)}-{max(seeds)}"
    return out


def read_progress_scores(eval_info_path: Path) -> list[float]:
    """Per-trial progress scores from one lerobot-eval `eval_info.json` (one task)."""
    path = Path(eval_info_path)
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing: the lerobot-eval stage did not write its eval_info.json")
    info = json.loads(path.read_text())
    scores: list[float] = []
    if "per_task" in info:  # lerobot 0.6 layout
        for task in info["per_task"]:
            metrics = task.get("metrics", {})
            scores.extend(metrics.get("progress", metrics.get("sum_rewards", [])))
    elif "per_episode" in info:  # older single-env layout
        scores = [ep.get("progress", ep["sum_reward"]) for ep in info["per_episode"]]
    if not scores:
        raise ValueError(f"{path} holds no per-episode results (keys: {sorted(info)})")
    return [float(s) for s in scores]
