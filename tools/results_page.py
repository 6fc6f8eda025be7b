"""Renders docs/results.md from the report files in docs/results/ (`make results`).

Each docs/results/*.json is a copy of a `report.json` that `claw-demo` or `claw-paper-eval` wrote. The
page has one section per file, in file-name order: its headline table and where it was measured
(the report's `provenance` block: command, commit, machine, date). Nothing on the page is typed by
hand, so it cannot drift from the runs. Standard library only.

    python tools/results_page.py           # write docs/results.md
    python tools/results_page.py --check   # exit 1 if docs/results.md is not what the reports give
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
RESULTS_DIR = ROOT / "docs" / "results"
OUTPUT = ROOT / "docs" / "results.md"

TASKS = {"push_duck": "Push", "cover_duck": "Cover", "push_and_cover_duck": "Push-and-Cover (0–3)"}
DEMO_ROWS = {"scratch": "Scratch", "claw_act": "claw_act (CLAW-pretrained)",
             "oracle": "Oracle (pretrained on the play's true actions)"}
ENVS = {"crafter": "Crafter", "procgen_climber": "Climber", "procgen_jumper": "Jumper", "procgen_ninja": "Ninja"}
TABLE_ROWS = {"claw": "CLAW", "claw_no_adv": "CLAW No-Adv", "lapo": "LAPO", "adaworld": "AdaWorld",
              "random": "Random"}
TABLE1_COLUMNS = {"greedy_wood": "Crafter Wood Harvest (%)", "greedy_wood_mean": "Crafter Avg. Wood",
                  "single_wood": "Crafter Wood Acquire (%)", "open_drawer": "OGBench Open Drawer (%)",
                  "close_drawer": "OGBench Close Drawer (%)", "push_button": "OGBench Push Button (%)"}
TABLE7_METRICS = {"psnr": "PSNR", "delta_psnr": "ΔPSNR"}


def fmt(v: Any, digits: int = 2, signed: bool = False) -> str:
    if not isinstance(v, (int, float)) or isinstance(v, bool):
        return "–"
    return f"{v:+.{digits}f}" if signed else f"{v:.{digits}f}"


def spread(cell: dict[str, Any] | None, digits: int = 2) -> str:
    """`mean ± std (n=N)` of a summarised cell, the mean alone when n is 1."""
    if not cell:
        return "–"
    if cell.get("n", 1) > 1:
        return f"{fmt(cell.get('mean'), digits)} ± {fmt(cell.get('std'), digits)} (n={cell['n']})"
    return fmt(cell.get("mean"), digits)


def table(head: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    return lines + ["| " + " | ".join(r) + " |" for r in rows]


def provenance(report: dict[str, Any]) -> str:
    p = report.get("provenance")
    if not isinstance(p, dict):
        return "provenance: not recorded"
    dirty = " (with uncommitted changes)" if p.get("dirty") else ""
    return (f"provenance: `{p.get('command', '?')}` at commit `{p.get('commit', '?')}`{dirty} "
            f"on {p.get('machine', '?')}, {p.get('date', '?')}")


def render_demo(r: dict[str, Any]) -> list[str]:
    tasks = r.get("tasks") or sorted({t for row in r["table3"].values() for t in row})
    vs = r.get("vs_scratch") or {}
    rows = []
    for row, per_task in r["table3"].items():
        cells = []
        for t in tasks:
            cell = spread(per_task.get(t))
            p = ((vs.get(row) or {}).get(t) or {}).get("welch", {}).get("p")
            cells.append(cell if p is None else f"{cell}; p {p:.2g}")
        rows.append([DEMO_ROWS.get(row, row), *cells])
    for row, per_task in (r.get("paper_table3") or {}).items():
        rows.append([f"paper (real UR5): {DEMO_ROWS.get(row, row)}", *(fmt(per_task.get(t), 1) for t in tasks)])
    lines = [(f"Table 3, progress score per trial, mean ± std (p: Welch's t-test against Scratch); "
             f"layout `{r.get('layout') or '?'}`."), ""]
    lines += table(["Method", *(TASKS.get(t, t) for t in tasks)], rows)
    diag = r.get("diagnostics") or {}
    meters = [("ΔPSNR (dB, training play)", fmt(diag.get("delta_psnr"), 3, signed=True)),
              ("latent effective rank", fmt(diag.get("latent_effective_rank"), 3)),
              ("leakage PSNR (dB)", fmt(diag.get("leakage_psnr"), 3, signed=True))]
    if "action_probe" in r:
        meters.append(("action probe R², mean dx, dy, dz (held-out play)", fmt(r["action_probe"].get("mean_r2_xyz"), 3)))
        meters.append(("pixel anchor R², the same", fmt((r.get("pixel_anchor") or {}).get("mean_r2_xyz"), 3)))
    if "leakage_probe" in r:
        meters.append(("next-state leak R²", fmt(r["leakage_probe"].get("mean_r2"), 3)))
    lines += ["", *table(["CLAW meter", "value"], [list(m) for m in meters])]
    if isinstance(r.get("total_wall_s"), (int, float)):
        lines += ["", f"Wall time of the invocation: {r['total_wall_s'] / 60:.1f} min."]
    return lines


def render_table7(r: dict[str, Any]) -> list[str]:
    envs, cells, paper = r["envs"], r["cells"], r.get("paper") or {}
    rows = []
    for row in r["rows"]:
        rows.append([f"{TABLE_ROWS.get(row, row)} (ours)",
                     *(spread(cells[row][e].get(m)) for e in envs for m in TABLE7_METRICS)])
        if row in paper:
            rows.append([f"{TABLE_ROWS.get(row, row)} (paper)",
                         *(fmt(paper[row][e].get(m)) for e in envs for m in TABLE7_METRICS)])
    head = ["Method", *(f"{ENVS.get(e, e)} {t}" for e in envs for t in TABLE7_METRICS.values())]
    return [("Table 7, PSNR and ΔPSNR (dB) under random latent actions on held-out episodes, "
            "mean ± std over lerobot-train seeds."), "", *table(head, rows)]


def render_table2(r: dict[str, Any]) -> list[str]:
    envs, cells, paper = r["envs"], r["cells"], r.get("paper") or {}

    def rate(c: dict[str, Any]) -> str:
        return f"{100 * c['success_rate']:.1f} % ({c.get('successes', '?')}/{c.get('n', '?')})"

    rows = []
    for row in r["rows"]:
        title = "Random plan" if row == "random" else TABLE_ROWS.get(row, row)
        rows.append([f"{title} (ours)", *(rate(cells[row][e]) for e in envs)])
        if row in paper:
            rows.append([f"{TABLE_ROWS.get(row, row)} (paper)", *(f"{fmt(paper[row].get(e))} %" for e in envs)])
    return ["Table 2, visual planning success rate (successes / problems).", "",
            *table(["Method", *(ENVS.get(e, e) for e in envs)], rows)]


def render_table1(r: dict[str, Any]) -> list[str]:
    cols, cells, paper = r["columns"], r["cells"], r.get("paper") or {}
    rows = []
    for row in r["rows"]:
        digits = [2 if c == "greedy_wood_mean" else 1 for c in cols]
        rows.append([f"{TABLE_ROWS.get(row, row)} (ours)", *(spread(cells[row][c], d) for c, d in zip(cols, digits))])
        if row in paper:
            rows.append([f"{TABLE_ROWS.get(row, row)} (paper)",
                         *(fmt(paper[row].get(c), d) for c, d in zip(cols, digits))])
    return [("Table 1, latent behaviour cloning with nearest-neighbour action lookup, mean ± std over "
            "lerobot-train seeds."), "", *table(["Method", *(TABLE1_COLUMNS.get(c, c) for c in cols)], rows)]


def _mean_and_n(cell: dict[str, Any] | None) -> str:
    return "–" if cell is None else f"{fmt(cell['mean'])} (n = {cell['n']})"


def render_table3(r: dict[str, Any]) -> list[str]:
    tasks, cells, tests, paper = r["tasks"], r["table3"], r.get("tests") or {}, r.get("paper_table3") or {}
    titles = r.get("row_titles") or {}
    rows = []
    for row in r["rows"]:
        test = tests.get(f"{row} − scratch")
        versus = "–" if test is None else f"{fmt(test['difference'], 3, signed=True)}, p {test['p']:.2g}"
        rows.append([f"{titles.get(row, row)} (ours)", *(_mean_and_n(cells[row].get(t)) for t in tasks), versus])
        if row in paper:
            rows.append([f"{titles.get(row, row)} (paper)", *(fmt(paper[row].get(t), 1) for t in tasks), "–"])
    return [(f"Table 3, mean progress with K = {r.get('k')} labelled demos per task after pretraining on "
             "action-free task videos; the last column is the paired, task-stratified difference to Scratch."), "",
            *table(["Method", *(TASKS.get(t, t) for t in tasks), "− Scratch, p"], rows)]


INTRO = ("Generated by `make results` (`python tools/results_page.py`) from the report files in "
         "docs/results/: each is a copy of a `report.json` that `claw-demo` or `claw-paper-eval` wrote, "
         "and its provenance line says which command, commit, machine and date produced it. "
         "To add one, see [results/README.md](results/README.md). The runs' history and what was "
         "learnt from them are in the [lab notebook](log/README.md).")
RENDERERS = {1: ("claw-paper-eval --table=1", render_table1), 2: ("claw-paper-eval --table=2", render_table2),
             3: ("claw-paper-eval --table=3", render_table3), 7: ("claw-paper-eval --table=7", render_table7)}


def render_section(name: str, report: dict[str, Any]) -> list[str]:
    if report.get("table") in RENDERERS:  # first: Table 3's report has a `table3` block like claw-demo's
        title, render = RENDERERS[report["table"]]
        body = render(report)
    elif "table3" in report:
        title, body = "claw-demo", render_demo(report)
    else:
        title, body = "unrecognised report", [f"Keys: {', '.join(sorted(report))}."]
    heading = f"## {title}, preset `{report.get('preset', '?')}` ({name})"
    return [heading, "", provenance(report), "", *body, ""]


def render_page(results_dir: Path) -> str:
    files = sorted(Path(results_dir).glob("*.json"))
    lines = ["<!-- Generated by tools/results_page.py from docs/results/*.json: do not edit by hand. -->",
             "# Results", "", INTRO, ""]
    if not files:
        lines += ["No report has been committed yet.", ""]
    for path in files:
        lines += render_section(path.name, json.loads(path.read_text()))
    return "\n".join(lines).rstrip("\n") + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if the page is stale, write nothing")
    parser.add_argument("--results", type=Path, default=RESULTS_DIR, help="folder of report JSON files")
    parser.add_argument("--output", type=Path, default=OUTPUT, help="the page to write or check")
    args = parser.parse_args(argv)
    page = render_page(args.results)
    if args.check:
        if not args.output.is_file() or args.output.read_text() != page:
            print(f"{args.output} is stale: run `make results` (python tools/results_page.py)", file=sys.stderr)
            return 1
        return 0
    args.output.write_text(page)
    return 0


if __name__ == "__main__":
    sys.exit(main())
