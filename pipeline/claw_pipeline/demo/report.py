"""The `claw-demo` report: the paper's Table 3 from lerobot-eval results, CLAW diagnostics, timings.

The progress score of a trial is the episode's sum of rewards as lerobot-eval records it
(`eval_info.json` → `per_task[*].metrics.sum_rewards`), because the `claw_ur5` env pays a reward of 1
once for each stage reached (docs/reference/sim.md, "Tasks and score"): 0/1 for Push and Cover, 0–3 for Push-Cover. An
`eval_info.json` that carries an explicit per-episode `progress` list takes precedence.

Each row is compared with Scratch, task by task, by two two-sided tests of the difference of the mean
progress (`claw_pipeline.common.stats`, through SciPy): Welch's unequal-variance t-test and a
permutation test of the difference of means (exact over every relabelling when there are at most
20,000, else 10,000 random relabellings with a fixed seed).
"""

import json
import math
from pathlib import Path
from typing import Any

from claw_pipeline.common.reports import read_progress_scores, write_report_files
from claw_pipeline.common.stats import PERMUTATION, WELCH, permutation_test, score_summary, welch_t_test
from claw_pipeline.demo.presets import TASK_TITLES

# Table 3 of the paper (real UR5, 10 trials each) — printed beside our figures for orientation only.
PAPER_TABLE3 = {
    "scratch": {"push_duck": 0.5, "cover_duck": 0.4, "push_and_cover_duck": 0.4},
    "claw_act": {"push_duck": 0.6, "cover_duck": 0.7, "push_and_cover_duck": 1.7},
}
ROW_TITLES = {"scratch": "Scratch", "claw_act": "claw_act (CLAW-pretrained)",
              "oracle": "Oracle (pretrained on the play's true actions)"}
PROBE_KEYS = ("action_probe", "pixel_anchor", "leakage_probe")
# Headline meters of the main claw-diagnose run, repeated beside the action probe.
HEADLINE = ("delta_psnr", "latent_effective_rank", "leakage_psnr")


def compare_to_scratch(table: dict[str, dict[str, dict[str, Any]]]) -> dict[str, dict[str, dict[str, Any]]]:
    """`{row: {task: {welch: {t, df, p}, permutation: {p, method, resamples}, mean_difference}}}` of every
    row but Scratch against Scratch, on the tasks both have."""
    if "scratch" not in table:
        return {}
    base = table["scratch"]
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for row, per_task in table.items():
        if row == "scratch":
            continue
        out[row] = {}
        for task, cell in per_task.items():
            if task not in base:
                continue
            ref = base[task]["scores"]
            out[row][task] = {"mean_difference": cell["mean"] - base[task]["mean"],
                              "welch": welch_t_test(cell["scores"], ref),
                              "permutation": permutation_test(cell["scores"], ref)}
    return out


def flatten_numbers(obj: Any, prefix: str = "") -> dict[str, float]:
    """`{"a": {"b": 1.0}}` → `{"a.b": 1.0}`; keeps only finite numbers (diagnostics JSON may nest)."""
    out: dict[str, float] = {}
    if isinstance(obj, dict):
        for k, v in obj.items():
            out.update(flatten_numbers(v, f"{prefix}{k}."))
    elif isinstance(obj, bool):
        pass
    elif isinstance(obj, int | float) and math.isfinite(obj):
        out[prefix.rstrip(".")] = float(obj)
    return out


def build_report(
    *,
    preset: str,
    tasks: list[str],
    eval_infos: dict[str, dict[str, Path]],
    diagnostics_path: Path | None,
    probe_path: Path | None = None,
    stages: list[dict[str, Any]],
    paths: dict[str, str],
    total_wall_s: float,
    layout: str | None = None,
) -> dict[str, Any]:
    """The report as a JSON-able dict. `eval_infos[row][task]` is an eval_info.json path; `probe_path` is
    the claw-diagnose JSON of held-out play with actions (its `action_probe`, `pixel_anchor`,
    `leakage_probe` are copied as they are; an R² is null where a dimension is constant on the test set)."""
    table = {row: {task: score_summary(read_progress_scores(p)) for task, p in per_task.items()}
             for row, per_task in eval_infos.items()}
    diagnostics = {}
    if diagnostics_path is not None and Path(diagnostics_path).is_file():
        diagnostics = flatten_numbers(json.loads(Path(diagnostics_path).read_text()))
    probe: dict[str, Any] = {}
    if probe_path is not None and Path(probe_path).is_file():
        found = json.loads(Path(probe_path).read_text())
        probe = {k: found[k] for k in PROBE_KEYS if k in found}
        if "action_probe_note" in found:
            probe["action_probe_note"] = found["action_probe_note"]
        probe["probe_dataset"] = found.get("dataset")
    return {
        "preset": preset,
        "tasks": tasks,
        "layout": layout,
        "table3": table,
        "vs_scratch": compare_to_scratch(table),
        "tests": {"welch": WELCH, "permutation": PERMUTATION},
        "paper_table3": PAPER_TABLE3,
        "score": "progress score per trial = stages reached in the episode (sum of the env's stage rewards; Push, Cover 0-1; Push-Cover 0-3)",
        "diagnostics": diagnostics,
        **probe,
        "stages": stages,
        "total_wall_s": total_wall_s,
        "paths": paths,
    }


def _cell(s: dict[str, Any]) -> str:
    return f"{s['mean']:.2f} ± {s['std']:.2f} (SEM {s['sem']:.2f}, n={s['n']})"


def _num(v: float | None, signed: bool = True) -> str:
    return "–" if v is None else (f"{v:+.3f}" if signed else f"{v:.3f}")


def _p(v: float | None) -> str:
    if v is None:
        return "–"
    return f"{v:.3g}" if v >= 1e-3 else f"{v:.1e}"


def render_comparisons(report: dict[str, Any]) -> list[str]:
    """p-values of every row against Scratch, then every trial's score."""
    tasks, lines = report["tasks"], []
    comparisons = report.get("vs_scratch") or {}
    if comparisons:
        lines += ["### Against Scratch", "",
                  f"Per cell: difference of the means; p of {report['tests']['welch']} (t, df); "
                  f"p of a {report['tests']['permutation']}.", "",
                  "| Method | " + " | ".join(TASK_TITLES.get(t, t) for t in tasks) + " |",
                  "| --- |" + " --- |" * len(tasks)]
        for row, per_task in comparisons.items():
            cells = []
            for t in tasks:
                c = per_task.get(t)
                if c is None:
                    cells.append("–")
                    continue
                w, perm = c["welch"], c["permutation"]
                detail = "" if w["t"] is None or w["df"] is None else f" (t {w['t']:+.2f}, df {w['df']:.1f})"
                cells.append(f"{c['mean_difference']:+.2f}; Welch p {_p(w['p'])}{detail}; permutation p {_p(perm['p'])}")
            lines.append(f"| {ROW_TITLES.get(row, row)} | " + " | ".join(cells) + " |")
        lines.append("")
    lines += ["### Per-trial scores", "", "| Method | task | scores (lerobot-eval's episode order) |", "| --- | --- | --- |"]
    for row, per_task in report["table3"].items():
        for t in tasks:
            if t in per_task:
                scores = " ".join(f"{x:g}" for x in per_task[t]["scores"])
                lines.append(f"| {ROW_TITLES.get(row, row)} | {TASK_TITLES.get(t, t)} | {scores} |")
    return lines + [""]


def _cv(cv: dict[str, Any] | None) -> str:
    """` (k-fold pooled ± fold std)` of a probe's `cv` block, or '' (older JSONs, --probe_folds=0)."""
    if not cv or cv.get("pooled") is None:
        return ""
    spread = "" if cv.get("std") is None else f" ± {cv['std']:.2f}"
    return f" ({cv['folds']}-fold {cv['pooled']:.2f}{spread})"


def render_probe(report: dict[str, Any]) -> list[str]:
    """The action probe table (latents vs the pixel anchor) with ΔPSNR, rank and leakage beside it."""
    if "action_probe" not in report:
        note = report.get("action_probe_note")
        return [f"Action probe: {note}", ""] if note else []
    ap, pa = report["action_probe"], report["pixel_anchor"]
    dims = list(ap["r2"])
    head = [f"| held-out play with actions (`{report.get('probe_dataset')}`) | " + " | ".join(dims) + " | mean dx,dy,dz |",
            "| --- |" + " --- |" * (len(dims) + 1)]
    rows = [
        ("action_probe R² (ridge, latent z)", ap["r2"], _num(ap["mean_r2_xyz"]) + _cv(ap.get("cv"))),
        (f"pixel_anchor R² (PCA-{pa['pca_components']} of o_(i+s) − o_i)", pa["r2"],
         _num(pa["mean_r2_xyz"]) + _cv(pa.get("cv"))),
        ("NN lookup mean abs. error (z)", ap["nn_error"], ""),
        ("chance mean abs. error (train mean action)", ap["nn_error_chance"], ""),
    ]
    lines = ["### Action probe", ""] + head
    for label, values, mean in rows:
        signed = "R²" in label
        lines.append(f"| {label} | " + " | ".join(_num(values[d], signed) for d in dims) + f" | {mean} |")
    lines += ["", f"Pairs {ap['frame_stride']} frame(s) apart: {ap['n_train_pairs']} train / {ap['n_test_pairs']} test "
                  f"({ap['n_train_episodes']} / {ap['n_test_episodes']} episodes)."]
    if "leakage_probe" in report:
        lp = report["leakage_probe"]
        lines.append(f"leakage_probe (R² of the next absolute state from z): mean {_num(lp['mean_r2'])}"
                     f"{_cv(lp.get('cv'))}; pixel anchor on the same: {_num(lp['pixel_anchor_mean_r2'])}"
                     f"{_cv(lp.get('pixel_anchor_cv'))}.")
    if "cv" in ap:
        lines.append(f"In brackets: the same figure under {ap['cv']['folds']}-fold cross-validation over the episodes "
                     "(each block held out in turn): the pooled out-of-fold R² ± the folds' standard deviation.")
    diag = report.get("diagnostics", {})
    beside = ", ".join(f"{k} {diag[k]:.4g}" for k in HEADLINE if k in diag)
    if beside:
        lines.append(f"Beside it (training play): {beside}.")
    return lines + [""]


def render_markdown(report: dict[str, Any]) -> str:
    """The report as Markdown: Table 3, diagnostics, stage timings, paths."""
    tasks = report["tasks"]
    lines = [f"# claw-demo report (preset `{report['preset']}`)", ""]
    lines += ["## Table 3 layout: progress score, mean ± std over trials", ""]
    if report.get("layout"):
        lines += [f"Teleop demos and every evaluation on the `{report['layout']}` layouts of the simulator; "
                  "play (training and held-out probe play) on `wide`.", ""]
    lines.append("| Method | " + " | ".join(TASK_TITLES.get(t, t) for t in tasks) + " |")
    lines.append("| --- |" + " --- |" * len(tasks))
    for row, per_task in report["table3"].items():
        cells = [_cell(per_task[t]) if t in per_task else "–" for t in tasks]
        lines.append(f"| {ROW_TITLES.get(row, row)} | " + " | ".join(cells) + " |")
    paper = report["paper_table3"]
    for row in ("scratch", "claw_act"):
        cells = [f"{paper[row][t]:.1f}" for t in tasks]
        lines.append(f"| paper (real UR5): {ROW_TITLES[row]} | " + " | ".join(cells) + " |")
    lines += ["", f"Score: {report['score']}.", ""]
    lines += render_comparisons(report)
    lines += ["## CLAW diagnostics (claw-diagnose)", ""]
    if report["diagnostics"]:
        lines += ["| metric | value |", "| --- | --- |"]
        lines += [f"| {k} | {v:.4g} |" for k, v in report["diagnostics"].items()]
    else:
        lines.append("(no diagnostics JSON was found)")
    lines += [""] + render_probe(report)
    lines += ["", "## Wall time per stage", "", "| stage | this run | wall time (s) |", "| --- | --- | --- |"]
    for st in report["stages"]:
        lines.append(f"| {st['title']} | {st['status']} | {st['wall_s']:.1f} |")
    lines += [f"| **total of the stages** | | {sum(s['wall_s'] for s in report['stages']):.1f} |",
              f"| this invocation | | {report['total_wall_s']:.1f} |", ""]
    lines += ["## Paths", "", "| what | path |", "| --- | --- |"]
    lines += [f"| {k} | `{v}` |" for k, v in report["paths"].items()]
    return "\n".join(lines) + "\n"


def write_report(report: dict[str, Any], output_dir: Path) -> tuple[Path, Path]:
    """Writes report.json and report.md into `output_dir`; returns both paths."""
    return write_report_files(report, output_dir, render_markdown)
