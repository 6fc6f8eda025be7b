"""Resumable result files of the episode- and problem-level commands (claw-plan, claw-lookup-eval).

An output folder holds `run.json` (the settings that change results) and `results.jsonl` (one line
per finished item, rewritten atomically), so a kill loses at most the item in progress and a rerun
with other settings is refused instead of mixing two runs.
"""

import json
import os
from pathlib import Path


def write_atomic(path: Path, text: str) -> None:
    """Write `text` to `path` through a temporary file and a rename: a reader sees the old or the new file."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def load_results(out: Path, settings: dict, result_keys: tuple[str, ...]) -> list[dict]:
    """Finished items of an earlier run into `out`; refused if any of `result_keys` differs from `settings`."""
    run_file = out / "run.json"
    if run_file.is_file():
        old = json.loads(run_file.read_text())
        diff = [k for k in result_keys if old.get(k) != settings.get(k)]
        if diff:
            raise ValueError(f"{run_file} was written with other settings ({', '.join(diff)}: "
                             f"{ {k: old.get(k) for k in diff} }); use a new --output_dir or the same flags")
    results_file = out / "results.jsonl"
    if not results_file.is_file():
        return []
    return [json.loads(line) for line in results_file.read_text().splitlines() if line.strip()]
