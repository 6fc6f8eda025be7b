"""The paper's figures for `claw-paper-eval` and the report built from the measured ones.

Table 7 (paper supplement "Controllability", `tab:psnr`): PSNR and Δ_t PSNR of CLAW and CLAW No-Adv
on Crafter and Procgen Climber / Jumper / Ninja. Ours are claw-diagnose's `psnr_rollout` and
`delta_psnr` (= psnr_rollout − psnr_random, docs/reference/claw-diagnose.md) on held-out episodes; each cell is the
mean over the lerobot-train seeds, with their sample std and SEM. Our table adds the LAPO and
AdaWorld rows (the paper has none for Table 7), on their own seeds.
"""

import json
import math
from pathlib import Path
from typing import Any

from claw_pipeline.common.stats import score_summary, welch_t_test
from claw_pipeline.paper_eval.table7.presets import TABLE7_PAPER_ROWS, TABLE7_ROWS

# Copied from the paper's tex, Table `tab:psnr` (dB).
PAPER_TABLE7 = {
    "claw": {
        "crafter": {"psnr": 8.31, "delta_psnr": 8.90},
        "procgen_climber": {"psnr": 15.87, "delta_psnr": 6.62},
        "procgen_jumper": {"psnr": 17.38, "delta_psnr": 10.21},
        "procgen_ninja": {"psnr": 20.51, "delta_psnr": 9.30},
    },
    "claw_no_adv": {
        "crafter": {"psnr": 1.33, "delta_psnr": 0.79},
        "procgen_climber": {"psnr": 10.74, "delta_psnr": 4.08},
        "procgen_jumper": {"psnr": 12.52, "delta_psnr": 5.52},
        "procgen_ninja": {"psnr": 20.41, "delta_psnr": 7.40},
    },
}
# The paper's training data per env (frames): 500 Procgen videos ≈ 70k frames per game, Crafter 62k.
PAPER_FRAMES = {"crafter": 62_000, "procgen_climber": 70_000, "procgen_jumper": 70_000, "procgen_ninja": 70_000}
ENV_TITLES = {"crafter": "Crafter", "procgen_climber": "Climber", "procgen_jumper": "Jumper", "procgen_ninja": "Ninja"}
ROW_TITLES = {"claw": "CLAW", "claw_no_adv": "CLAW No-Adv", "lapo": "LAPO", "adaworld": "AdaWorld"}
METRICS = {"psnr": "psnr_rollout", "delta_psnr": "delta_psnr"}  # Table 7 column → claw-diagnose key
METRIC_TITLES = {"psnr": "PSNR↑", "delta_psnr": "ΔPSNR↑"}


def read_diagnostics(path: Path) -> dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing: its claw-diagnose stage did not write it")
    result = json.loads(path.read_text())
    for key in METRICS.values():
        value = result.get(key)
        if not isinstance(value, int | float) or not math.isfinite(value):
            raise ValueError(f"{path}: {key} is {value!r}, not a finite number")
    return result


def build_table7(
    *, preset: str, envs: list[str], seeds: list[int], baseline_seeds: list[int],
    diagnostics: dict[str, dict[str, dict[int, Path]]],
    data: dict[str, dict[str, Any]], protocol: dict[str, Any], stages: list[dict[str, Any]],
    paths: dict[str, str], total_wall_s: float,
) -> dict[str, Any]:
    """`diagnostics[row][env][seed]` is a claw-diagnose JSON (a row's seeds are its keys); returns the
    report as a JSON-able dict."""
    cells: dict[str, dict[str, Any]] = {}
    for row in TABLE7_ROWS:
        cells[row] = {}
        for env in envs:
            found = {seed: read_diagnostics(path) for seed, path in diagnostics[row][env].items()}
            cell: dict[str, Any] = {}
            for column, key in METRICS.items():
                cell[column] = score_summary([float(d[key]) for d in found.values()])
            cell["seeds"] = list(found)
            cell["per_seed"] = {str(s): {k: d[k] for k in ("psnr_rollout", "psnr_random", "delta_psnr",
                                                           "psnr_copy_first", "latent_effective_rank",
                                                           "leakage_psnr", "num_samples", "train_step")
                                         if k in d} for s, d in found.items()}
            cells[row][env] = cell
    vs = {env: {column: welch_t_test(cells["claw"][env][column]["scores"], cells["claw_no_adv"][env][column]["scores"])
                for column in METRICS} for env in envs}
    return {
        "table": 7, "preset": preset, "envs": list(envs), "rows": list(TABLE7_ROWS), "seeds": list(seeds),
        "baseline_seeds": list(baseline_seeds), "cells": cells, "claw_vs_no_adv": vs,
        "paper": {r: {e: PAPER_TABLE7[r][e] for e in envs} for r in TABLE7_PAPER_ROWS},
        "paper_frames": {e: PAPER_FRAMES[e] for e in envs}, "data": data, "protocol": protocol,
        "stages": stages, "total_wall_s": total_wall_s, "paths": paths,
    }


def _mean_sd(s: dict[str, Any]) -> str:
    return f"{s['mean']:.2f} ± {s['std']:.2f}" if s["n"] > 1 else f"{s['mean']:.2f}"


def _p(p: float | None) -> str:
    return "–" if p is None else (f"{p:.3g}" if p >= 1e-3 else f"{p:.1e}")


def render_table7(report: dict[str, Any]) -> str:
    envs, cells, paper = report["envs"], report["cells"], report["paper"]
    n = len(report["seeds"])
    head = "| Method | " + " | ".join(f"{ENV_TITLES[e]} {METRIC_TITLES[c]}" for e in envs for c in METRICS) + " |"
    lines = [
        f"# claw-paper-eval report: Table 7 (preset `{report['preset']}`)", "",
        "## Table 7: PSNR and ΔPSNR (dB) under random latent actions", "",
        f"Ours: claw-diagnose on held-out episodes (seeds from {report['protocol']['eval_seed']}, training video "
        f"from {report['protocol']['train_seed']}); mean ± sample std over {n} lerobot-train seeds "
        f"{report['seeds']} (LAPO and AdaWorld: {report['baseline_seeds']}; one seed has no spread). Paper: Table 7 "
        "of the paper, printed beside ours; it has no LAPO or AdaWorld row.", "",
        head, "| --- |" + " --- |" * (2 * len(envs)),
    ]
    for row in report["rows"]:
        lines.append(f"| {ROW_TITLES[row]} (ours) | "
                     + " | ".join(_mean_sd(cells[row][e][c]) for e in envs for c in METRICS) + " |")
        if row in paper:
            lines.append(f"| {ROW_TITLES[row]} (paper) | "
                         + " | ".join(f"{paper[row][e][c]:.2f}" for e in envs for c in METRICS) + " |")
    lines += ["", "### Spread and CLAW vs No-Adv", "",
              "Per cell: mean, sample std, SEM over seeds; Welch's two-sided t-test of CLAW against CLAW No-Adv.", "",
              "| env | metric | CLAW | CLAW No-Adv | Welch p |", "| --- | --- | --- | --- | --- |"]
    for e in envs:
        for c in METRICS:
            a, b = cells["claw"][e][c], cells["claw_no_adv"][e][c]
            lines.append(f"| {ENV_TITLES[e]} | {METRIC_TITLES[c]} | {a['mean']:.2f} ± {a['std']:.2f} (SEM {a['sem']:.2f}, n={a['n']}) "
                         f"| {b['mean']:.2f} ± {b['std']:.2f} (SEM {b['sem']:.2f}, n={b['n']}) "
                         f"| {_p(report['claw_vs_no_adv'][e][c]['p'])} |")
    lines += ["", "### Per seed", "", "| row | env | seed | psnr_rollout | psnr_random | delta_psnr | psnr_copy_first | eff. rank | clips |",
              "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for row in report["rows"]:
        for e in envs:
            for seed, d in cells[row][e]["per_seed"].items():
                lines.append(f"| {ROW_TITLES[row]} | {ENV_TITLES[e]} | {seed} | {d['psnr_rollout']:.2f} | {d['psnr_random']:.2f} "
                             f"| {d['delta_psnr']:+.2f} | {d.get('psnr_copy_first', float('nan')):.2f} "
                             f"| {d.get('latent_effective_rank', float('nan')):.2f} | {d.get('num_samples', '–')} |")
    lines += ["", "### Data (frames) against the paper's", "",
              "| env | training episodes | training frames | paper's training frames | held-out episodes | held-out frames |",
              "| --- | --- | --- | --- | --- | --- |"]
    for e in envs:
        tr, ev = report["data"][e]["train"], report["data"][e]["eval"]
        lines.append(f"| {ENV_TITLES[e]} | {tr['episodes']} (seeds {tr.get('seeds', '?')}) | {tr['frames']:,} "
                     f"| {report['paper_frames'][e]:,} | {ev['episodes']} (seeds {ev.get('seeds', '?')}) | {ev['frames']:,} |")
    lines += ["", "### Protocol", ""] + [f"- {k}: {v}" for k, v in report["protocol"].items()]
    lines += ["", "### Stages", "", "| stage | status | wall (s) |", "| --- | --- | --- |"]
    lines += [f"| {s['title']} | {s['status']} | {s['wall_s']:.1f} |" for s in report["stages"]]
    lines += ["", f"Total wall time of this invocation: {report['total_wall_s']:.1f} s.", ""]
    return "\n".join(lines)
