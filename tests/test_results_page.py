"""tools/results_page.py: docs/results.md rendered from report.json copies, and its --check."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("results_page", ROOT / "tools" / "results_page.py")
results_page = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(results_page)

PROVENANCE = {"command": "claw-demo --output_dir=outputs/claw-demo", "commit": "0123abc4567def", "dirty": False,
              "machine": "test-host (2 CPU cores)", "date": "2026-12-22T10:00:00+00:00"}


def _cell(mean: float, std: float, n: int) -> dict:
    return {"mean": mean, "std": std, "sem": std / n**0.5, "n": n, "scores": [mean] * n}


def demo_report() -> dict:
    """The shape of claw-demo's build_report (only what the page reads, plus a few others)."""
    tasks = ["push_duck", "cover_duck", "push_and_cover_duck"]
    table3 = {"scratch": {t: _cell(0.5, 0.51, 20) for t in tasks},
              "claw_act": {"push_duck": _cell(0.75, 0.44, 20), "cover_duck": _cell(0.25, 0.44, 20),
                           "push_and_cover_duck": _cell(0.5, 0.83, 20)}}
    welch = {"t": 1.6, "df": 37.0, "p": 0.113}
    return {
        "preset": "cpu", "tasks": tasks, "layout": "table", "table3": table3,
        "vs_scratch": {"claw_act": {t: {"mean_difference": 0.1, "welch": welch, "permutation": {"p": 0.19}}
                                    for t in tasks}},
        "paper_table3": {"scratch": {"push_duck": 0.5, "cover_duck": 0.4, "push_and_cover_duck": 0.4}},
        "diagnostics": {"delta_psnr": 1.548, "latent_effective_rank": 8.455, "leakage_psnr": 0.054},
        "action_probe": {"mean_r2_xyz": 0.479}, "pixel_anchor": {"mean_r2_xyz": 0.373},
        "leakage_probe": {"mean_r2": 0.192},
        "stages": [{"title": "train claw", "status": "ran", "wall_s": 846.7}], "total_wall_s": 1506.0,
        "paths": {}, "provenance": PROVENANCE,
    }


def table7_report() -> dict:
    """The shape of claw-paper-eval --table=7's build_table7; no provenance block."""
    envs = ["crafter", "procgen_ninja"]
    cells = {row: {e: {"psnr": _cell(24.73, 0.32, 2), "delta_psnr": _cell(1.80, 0.56, 2)} for e in envs}
             for row in ("claw", "claw_no_adv")}
    return {"table": 7, "preset": "cpu", "envs": envs, "rows": ["claw", "claw_no_adv"], "seeds": [0, 1],
            "cells": cells, "paper": {"claw": {e: {"psnr": 8.31, "delta_psnr": 8.90} for e in envs}}}


def write(tmp_path: Path, reports: dict[str, dict]) -> tuple[Path, Path]:
    folder = tmp_path / "results"
    folder.mkdir()
    for name, report in reports.items():
        (folder / name).write_text(json.dumps(report))
    return folder, tmp_path / "results.md"


def test_page_has_the_figures_and_provenance(tmp_path):
    folder, out = write(tmp_path, {"demo-cpu.json": demo_report(), "table7-cpu.json": table7_report()})
    assert results_page.main(["--results", str(folder), "--output", str(out)]) == 0
    page = out.read_text()
    assert "make results" in page and "tools/results_page.py" in page
    assert page.index("demo-cpu.json") < page.index("table7-cpu.json")  # file-name order
    demo = page[page.index("## claw-demo"):page.index("## claw-paper-eval")]
    for figure in ("0.75 ± 0.44 (n=20); p 0.11", "0.25 ± 0.44 (n=20)", "+1.548", "8.455", "0.479", "0.373", "0.192"):
        assert figure in demo, figure
    assert "| paper (real UR5): Scratch | 0.5 | 0.4 | 0.4 |" in demo
    assert ("provenance: `claw-demo --output_dir=outputs/claw-demo` at commit `0123abc4567def` "
            "on test-host (2 CPU cores), 2026-12-22T10:00:00+00:00") in demo
    table7 = page[page.index("## claw-paper-eval --table=7"):]
    assert "| CLAW (ours) | 24.73 ± 0.32 (n=2) | 1.80 ± 0.56 (n=2) |" in table7
    assert "| CLAW (paper) | 8.31 | 8.90 |" in table7
    assert "provenance: not recorded" in table7


def test_output_is_deterministic_and_marks_dirty_trees(tmp_path):
    report = demo_report()
    report["provenance"] = {**PROVENANCE, "dirty": True}
    folder, out = write(tmp_path, {"demo-cpu.json": report})
    first = results_page.render_page(folder)
    assert first == results_page.render_page(folder)
    assert "(with uncommitted changes)" in first


def test_check_detects_a_stale_page(tmp_path, capsys):
    folder, out = write(tmp_path, {"demo-cpu.json": demo_report()})
    args = ["--results", str(folder), "--output", str(out)]
    assert results_page.main([*args, "--check"]) == 1  # no page yet
    assert results_page.main(args) == 0
    assert results_page.main([*args, "--check"]) == 0
    (folder / "table7-cpu.json").write_text(json.dumps(table7_report()))  # a new report, page not rebuilt
    assert results_page.main([*args, "--check"]) == 1
    assert "stale" in capsys.readouterr().err
    results_page.main(args)
    out.write_text(out.read_text().replace("0.479", "0.5"))  # a hand edit
    assert results_page.main([*args, "--check"]) == 1


def test_empty_folder_says_so(tmp_path):
    folder, out = write(tmp_path, {})
    assert "No report has been committed yet." in results_page.render_page(folder)


def test_committed_page_is_current():
    """docs/results.md is what docs/results/*.json give (run `make results` after adding a report)."""
    assert results_page.main(["--check"]) == 0


def test_tables_1_and_2_render(tmp_path):
    table2 = {"table": 2, "preset": "cpu", "envs": ["crafter"], "rows": ["claw", "random"],
              "cells": {"claw": {"crafter": {"success_rate": 0.2, "sem": 0.133, "successes": 2, "n": 10}},
                        "random": {"crafter": {"success_rate": 0.2, "sem": 0.133, "successes": 2, "n": 10}}},
              "paper": {"claw": {"crafter": 68.33}}}
    table1 = {"table": 1, "preset": "cpu", "columns": ["greedy_wood", "greedy_wood_mean"], "rows": ["claw"],
              "cells": {"claw": {"greedy_wood": _cell(40.0, 14.1, 2), "greedy_wood_mean": _cell(0.55, 0.07, 2)}},
              "paper": {"claw": {"greedy_wood": 86.0, "greedy_wood_mean": 4.46}}}
    folder, _ = write(tmp_path, {"table1-cpu.json": table1, "table2-cpu.json": table2})
    page = results_page.render_page(folder)
    assert "| CLAW (ours) | 40.0 ± 14.1 (n=2) | 0.55 ± 0.07 (n=2) |" in page
    assert "| CLAW (paper) | 86.0 | 4.46 |" in page
    assert "| CLAW (ours) | 20.0 % (2/10) |" in page and "| CLAW (paper) | 68.33 % |" in page
    assert "| Random plan (ours) | 20.0 % (2/10) |" in page


def test_table3_renders_as_table3_not_as_the_demo(tmp_path):
    """Table 3's report has a `table3` block as claw-demo's does; its `table` number decides."""
    table3 = {"table": 3, "preset": "cpu", "tasks": ["push_duck"], "k": 20, "rows": ["scratch", "claw"],
              "row_titles": {"scratch": "Scratch", "claw": "CLAW"},
              "table3": {"scratch": {"push_duck": _cell(0.02, 0.14, 100)}, "claw": {"push_duck": _cell(0.06, 0.24, 100)}},
              "tests": {"claw − scratch": {"difference": 0.04, "p": 0.21}},
              "paper_table3": {"claw": {"push_duck": 0.6}}}
    folder, _ = write(tmp_path, {"table3-cpu.json": table3})
    page = results_page.render_page(folder)
    assert "## claw-paper-eval --table=3, preset `cpu`" in page
    assert "| CLAW (ours) | 0.06 (n = 100) | +0.040, p 0.21 |" in page and "| CLAW (paper) | 0.6 | – |" in page
    assert "| Scratch (ours) | 0.02 (n = 100) | – |" in page
