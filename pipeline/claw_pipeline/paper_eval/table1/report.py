"""The paper's Table 1 (`tab:crafter_bc_eval`) and the report built from `claw-lookup-eval`'s summaries.

Columns: Crafter Greedy Wood success ("Wood Harvest", %), its mean wood ("Avg. Wood"), Single Wood
success ("Wood Acquire", %), OGBench Open Drawer / Close Drawer / Push Button success (%). Rows:
Random, LAPO, AdaWorld, CLAW. A cell is the mean over the lerobot-train seeds of each seed's figure
over its evaluation episodes; the report keeps the std and SEM over seeds and, per seed, the SEM
over episodes (the only spread of the Random row, which has no training).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from claw_pipeline.common.stats import score_summary

# Copied from the paper's tex, Table `tab:crafter_bc_eval`.
PAPER_TABLE1 = {
    "random": {"greedy_wood": 25.0, "greedy_wood_mean": 0.28, "single_wood": 27.5, "open_drawer": 2.5,
               "close_drawer": 14.5, "push_button": 8.0},
    "lapo": {"greedy_wood": 35.5, "greedy_wood_mean": 1.12, "single_wood": 38.0, "open_drawer": 4.5,
             "close_drawer": 39.5, "push_button": 9.5},
    "adaworld": {"greedy_wood": 43.5, "greedy_wood_mean": 1.60, "single_wood": 46.5, "open_drawer": 7.5,
                 "close_drawer": 29.0, "push_button": 16.5},
    "claw": {"greedy_wood": 86.0, "greedy_wood_mean": 4.46, "single_wood": 84.0, "open_drawer": 13.5,
             "close_drawer": 42.0, "push_button": 15.0},
}
ROW_TITLES = {"random": "Random", "lapo": "LAPO", "adaworld": "AdaWorld", "claw": "CLAW"}
# column id → (task, metric, title)
COLUMNS = {
    "greedy_wood": ("greedy_wood", "success", "Crafter Wood Harvest (%)"),
    "greedy_wood_mean": ("greedy_wood", "wood", "Crafter Avg. Wood"),
    "single_wood": ("single_wood", "success", "Crafter Wood Acquire (%)"),
    "open_drawer": ("open_drawer", "success", "OGBench Open Drawer (%)"),
    "close_drawer": ("close_drawer", "success", "OGBench Close Drawer (%)"),
    "push_button": ("push_button", "success", "OGBench Push Button (%)"),
}


def read_lookup_summary(path: Path, episodes: int | None = None) -> dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing: its claw-lookup-eval stage did not write it")
    s = json.loads(path.read_text())
    rate = s.get("success", {}).get("success_rate")
    if not isinstance(rate, int | float) or not math.isfinite(rate):
        raise ValueError(f"{path}: success_rate is {rate!r}, not a finite number")
    if episodes is not None and s.get("episodes") != episodes:
        raise ValueError(f"{path}: {s.get('episodes')} episodes, expected {episodes}")
    return s


def columns_for(tasks: list[str]) -> list[str]:
    return [c for c, (task, _, _) in COLUMNS.items() if task in tasks]


def _value(summary: dict, metric: str) -> float:
    return 100.0 * summary["success"]["success_rate"] if metric == "success" else summary["wood"]["mean"]


def _episode_sem(summary: dict, metric: str) -> float | None:
    if metric == "success":
        sem = summary["success"]["sem"]
        return None if sem is None else 100.0 * sem
    return summary["wood"]["sem"]


def build_table1(*, preset: str, tasks: list[str], seeds: list[int], summaries: dict[str, dict[str, dict[int, Path]]],
                 data: dict[str, Any], protocol: dict[str, Any], stages: list[dict[str, Any]],
                 paths: dict[str, str], total_wall_s: float, episodes: int, eval_seed: int) -> dict[str, Any]:
    """`summaries[row][task][seed]` is a claw-lookup-eval summary.json (Random: one entry)."""
    columns = columns_for(tasks)
    cells: dict[str, dict[str, Any]] = {}
    for row, per_task in summaries.items():
        cells[row] = {}
        for column in columns:
            task, metric, _ = COLUMNS[column]
            found = {seed: read_lookup_summary(p, episodes) for seed, p in per_task[task].items()}
            cell = score_summary([_value(found[s], metric) for s in found])
            cell["seeds"] = list(found)
            cell["per_seed"] = {str(s): {"value": _value(v, metric), "episode_sem": _episode_sem(v, metric),
                                         "successes": v["success"]["successes"], "episodes": v["episodes"],
                                         "mean_steps": v.get("mean_steps")} for s, v in found.items()}
            cells[row][column] = cell
    return {"table": 1, "preset": preset, "tasks": list(tasks), "columns": columns, "rows": list(summaries),
            "seeds": list(seeds), "episodes": episodes, "eval_seed": eval_seed, "cells": cells,
            "paper": {r: {c: PAPER_TABLE1[r][c] for c in columns} for r in summaries},
            "data": data, "protocol": protocol, "stages": stages, "total_wall_s": total_wall_s, "paths": paths}


def _digits(column: str) -> int:
    return 2 if COLUMNS[column][1] == "wood" else 1


def _fmt(cell: dict, column: str) -> str:
    digits = _digits(column)
    if cell["n"] > 1:
        return f"{cell['mean']:.{digits}f} ± {cell['std']:.{digits}f}"
    sem = next(iter(cell["per_seed"].values()))["episode_sem"]
    return f"{cell['mean']:.{digits}f}" + ("" if sem is None else f" (SEM {sem:.{digits}f})")


def render_table1(report: dict[str, Any]) -> str:
    cols, cells, paper = report["columns"], report["cells"], report["paper"]
    n = len(report["seeds"])
    lines = [
        f"# claw-paper-eval report: Table 1 (preset `{report['preset']}`)", "",
        "## Table 1: latent action policy learning (latent BC + nearest-neighbour action lookup)", "",
        f"Ours: claw-lookup-eval over {report['episodes']} held-out episodes per task (episode i from seed "
        f"{report['eval_seed']} + i); LAM rows: mean ± sample std over {n} lerobot-train seeds "
        f"{report['seeds']} (with one seed: the SEM over episodes); Random: one run, SEM over episodes. "
        "Paper: Table 1 of the paper, printed beside ours.", "",
        "| Method | " + " | ".join(COLUMNS[c][2] for c in cols) + " |",
        "| --- |" + " --- |" * len(cols),
    ]
    for row in report["rows"]:
        lines.append(f"| {ROW_TITLES[row]} (ours) | " + " | ".join(_fmt(cells[row][c], c) for c in cols) + " |")
        lines.append(f"| {ROW_TITLES[row]} (paper) | " + " | ".join(f"{paper[row][c]:.{_digits(c)}f}" for c in cols) + " |")
    lines += ["", "### Per seed", "", "| row | column | seed | value | SEM over episodes | successes / episodes | mean steps |",
              "| --- | --- | --- | --- | --- | --- | --- |"]
    for row in report["rows"]:
        for c in cols:
            for seed, d in cells[row][c]["per_seed"].items():
                sem = "–" if d["episode_sem"] is None else f"{d['episode_sem']:.2f}"
                lines.append(f"| {ROW_TITLES[row]} | {COLUMNS[c][2]} | {seed} | {d['value']:.2f} | {sem} "
                             f"| {d['successes']}/{d['episodes']} | {d['mean_steps']:.1f} |")
    lines += ["", "### Data", "", "| dataset | episodes | frames | seeds |", "| --- | --- | --- | --- |"]
    lines += [f"| {name} | {d['episodes']} | {d['frames']:,} | {d.get('seeds', '?')} |" for name, d in report["data"].items()]
    lines += ["", "### Protocol", ""] + [f"- {k}: {v}" for k, v in report["protocol"].items()]
    lines += ["", "### Stages", "", "| stage | status | wall (s) |", "| --- | --- | --- |"]
    lines += [f"| {s['title']} | {s['status']} | {s['wall_s']:.1f} |" for s in report["stages"]]
    lines += ["", f"Total wall time of this invocation: {report['total_wall_s']:.1f} s.", ""]
    return "\n".join(lines)
