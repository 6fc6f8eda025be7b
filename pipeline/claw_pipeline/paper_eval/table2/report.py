"""Table 2's figures (the paper's) and its report (ours): visual planning success rates.

Paper, Table `tab:visual_planning_procgen` ("Visual planning evaluations on Procgen"): success rate
(%) of MPC-CEM through each method's world model on Crafter, Jumper, Climber, Ninja; no spread and no
random row are given (every rate is a multiple of 1/60, consistent with 60 problems per cell). Ours:
claw-plan's `summary.json` per row and env, success rate ± SEM over the n problems; the random-plan
row is claw-plan's random baseline on the same problems (from the CLAW run).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from claw_pipeline.paper_eval.table2.presets import TABLE2_ROWS
from claw_pipeline.paper_eval.table7.report import ENV_TITLES

# Copied from the paper's tex (%).
PAPER_TABLE2 = {
    "lapo": {"crafter": 46.67, "procgen_jumper": 58.33, "procgen_climber": 53.33, "procgen_ninja": 48.33},
    "adaworld": {"crafter": 53.33, "procgen_jumper": 56.67, "procgen_climber": 66.67, "procgen_ninja": 46.67},
    "claw": {"crafter": 68.33, "procgen_jumper": 63.33, "procgen_climber": 60.00, "procgen_ninja": 56.67},
}
ROWS = (*TABLE2_ROWS, "random")
ROW_TITLES = {"lapo": "LAPO", "adaworld": "AdaWorld", "claw": "CLAW", "random": "Random plan"}


def read_plan_summary(path: Path, arm: str = "claw") -> dict[str, Any]:
    """claw-plan's summary.json, checked: `arm` (claw = the model's MPC run, or random) has a rate."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing: its claw-plan stage did not write it")
    summary = json.loads(path.read_text())
    stats = summary.get(arm)
    if not isinstance(stats, dict) or not isinstance(stats.get("success_rate"), int | float) \
            or not math.isfinite(stats["success_rate"]) or not stats.get("n"):
        raise ValueError(f"{path}: no finite success rate for {arm!r} ({stats!r})")
    return summary


def _cell(summary: dict[str, Any], arm: str) -> dict[str, Any]:
    s = summary[arm]
    return {"success_rate": s["success_rate"], "sem": s["sem"], "successes": s["successes"], "n": s["n"],
            "closer_than_start": s.get("closer_than_start"), "mean_final_mse": s.get("mean_final_mse"),
            "objective": summary.get("objective") if arm != "random" else None,
            "latent_space": summary.get("latent_space") if arm != "random" else None}


def build_table2(*, preset: str, envs: list[str], summaries: dict[str, dict[str, Path]], data: dict[str, Any],
                 protocol: dict[str, Any], stages: list[dict[str, Any]], paths: dict[str, str],
                 total_wall_s: float) -> dict[str, Any]:
    """`summaries[row][env]` is the claw-plan summary.json of that row (random: CLAW's run's random arm)."""
    cells: dict[str, dict[str, Any]] = {row: {} for row in ROWS}
    for env in envs:
        for row in TABLE2_ROWS:
            cells[row][env] = _cell(read_plan_summary(summaries[row][env]), "claw")
        cells["random"][env] = _cell(read_plan_summary(summaries["claw"][env], "random"), "random")
    return {"table": 2, "preset": preset, "envs": list(envs), "rows": list(ROWS), "cells": cells,
            "paper": {r: {e: PAPER_TABLE2[r][e] for e in envs} for r in PAPER_TABLE2},
            "data": data, "protocol": protocol, "stages": stages, "total_wall_s": total_wall_s, "paths": paths}


def _rate(c: dict[str, Any]) -> str:
    sem = "n/a" if c["sem"] is None else f"{100 * c['sem']:.1f}"
    return f"{100 * c['success_rate']:.1f} ± {sem} % (n={c['n']})"


def render_table2(report: dict[str, Any]) -> str:
    envs, cells, paper = report["envs"], report["cells"], report["paper"]
    lines = [
        f"# claw-paper-eval report: Table 2 (preset `{report['preset']}`)", "",
        "## Table 2: visual planning success rate (MPC-CEM to a goal image)", "",
        "Ours: claw-plan on problems from seeds " + str(report["protocol"]["plan_seed"]) + "; success rate ± SEM "
        "over the n problems (SEM = sample std / √n). Paper: Table `tab:visual_planning_procgen`, beside ours "
        "(no spread, no random row given).", "",
        "| Method | " + " | ".join(ENV_TITLES[e] for e in envs) + " |", "| --- |" + " --- |" * len(envs),
    ]
    for row in report["rows"]:
        lines.append(f"| {ROW_TITLES[row]} (ours) | " + " | ".join(_rate(cells[row][e]) for e in envs) + " |")
        if row in paper:
            lines.append(f"| {ROW_TITLES[row]} (paper) | " + " | ".join(f"{paper[row][e]:.2f} %" for e in envs) + " |")
    lines += ["", "### Per cell", "", "| row | env | successes | closer than start | mean final MSE | latent space |",
              "| --- | --- | --- | --- | --- | --- |"]
    for row in report["rows"]:
        for e in envs:
            c = cells[row][e]
            closer = "–" if c["closer_than_start"] is None else f"{c['closer_than_start']:.2f}"
            mse = "–" if c["mean_final_mse"] is None else f"{c['mean_final_mse']:.4f}"
            lines.append(f"| {ROW_TITLES[row]} | {ENV_TITLES[e]} | {c['successes']}/{c['n']} | {closer} | {mse} "
                         f"| {c['latent_space'] or 'random env actions'} |")
    lines += ["", "### Data", "", "| env | training episodes | training frames | lookup episodes | lookup frames |",
              "| --- | --- | --- | --- | --- |"]
    for e in envs:
        tr, lk = report["data"][e]["train"], report["data"][e]["lookup"]
        lines.append(f"| {ENV_TITLES[e]} | {tr['episodes']} (seeds {tr.get('seeds', '?')}) | {tr['frames']:,} "
                     f"| {lk['episodes']} (seeds {lk.get('seeds', '?')}) | {lk['frames']:,} |")
    lines += ["", "### Protocol", ""] + [f"- {k}: {v}" for k, v in report["protocol"].items()]
    lines += ["", "### Stages", "", "| stage | status | wall (s) |", "| --- | --- | --- |"]
    lines += [f"| {s['title']} | {s['status']} | {s['wall_s']:.1f} |" for s in report["stages"]]
    lines += ["", f"Total wall time of this invocation: {report['total_wall_s']:.1f} s.", ""]
    return "\n".join(lines)
