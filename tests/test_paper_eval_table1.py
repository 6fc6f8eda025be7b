"""`claw-paper-eval --table=1 --preset=quick` end to end on one task (every real command), then resume."""

from __future__ import annotations

import json
import math
import re

import pytest
from conftest import run_cli

from claw_pipeline.paper_eval.table1.presets import EVAL_SEED, TABLE1_LAM_ROWS, TABLE1_ROWS, get_table1_preset
from claw_pipeline.paper_eval.table1.report import PAPER_TABLE1

TASK = "greedy_wood"
COLUMNS = ("greedy_wood", "greedy_wood_mean")
PRESET = get_table1_preset("quick")
# Two recordings (LAM video = Greedy Wood expert video, lookup set), the Random evaluation, and per
# LAM row and seed: train the LAM, relabel, train BC, evaluate.
N_STAGES = 3 + 4 * len(TABLE1_LAM_ROWS) * len(PRESET.seeds)
CMD = ["claw-paper-eval", "--table=1", "--preset=quick", f"--envs={TASK}"]


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper_eval_t1") / "t1"
    proc = run_cli([*CMD, f"--output_dir={out}"], timeout=1800)
    return out, proc


def eval_dir(out, row, seed):
    return out / "evals" / (f"random_{TASK}" if row == "random" else f"{row}_{TASK}_s{seed}")


@pytest.mark.slow
def test_quick_table1_has_every_cell_measured(quick_run):
    out, proc = quick_run
    report = json.loads((out / "report.json").read_text())
    assert report["table"] == 1 and report["tasks"] == [TASK] and report["rows"] == list(TABLE1_ROWS)
    assert report["columns"] == list(COLUMNS) and report["episodes"] == PRESET.eval_episodes
    for row in TABLE1_ROWS:
        seeds = [0] if row == "random" else list(PRESET.seeds)
        on_disk = [json.loads((eval_dir(out, row, s) / "summary.json").read_text()) for s in seeds]
        for seed, d in zip(seeds, on_disk, strict=True):
            episodes = [json.loads(x) for x in (eval_dir(out, row, seed) / "results.jsonl").read_text().splitlines()]
            assert [e["seed"] for e in episodes] == [EVAL_SEED + i for i in range(PRESET.eval_episodes)]
            assert d["success"]["successes"] == sum(e["success"] for e in episodes)
            assert d["settings"]["random"] == (row == "random") and d["settings"]["max_steps"] == PRESET.eval_max_steps["crafter"]
        success, wood = report["cells"][row]["greedy_wood"], report["cells"][row]["greedy_wood_mean"]
        # Measured: each seed's figure is the one its claw-lookup-eval run wrote.
        assert success["scores"] == [100.0 * d["success"]["success_rate"] for d in on_disk]
        assert wood["scores"] == [d["wood"]["mean"] for d in on_disk]
        for cell in (success, wood):
            assert cell["n"] == len(seeds) and all(math.isfinite(x) for x in cell["scores"])
        assert report["paper"][row] == {c: PAPER_TABLE1[row][c] for c in COLUMNS}
        if row != "random":  # the BC policy was trained on this row's latents, looked up through this LAM
            s = on_disk[0]["settings"]
            assert f"/lam_{row}_crafter_s" in s["lam"] and f"/bc_{row}_{TASK}_s" in s["policy"]
            relabel = json.loads((out / "datasets" / f"latents_{row}_{TASK}_s{seeds[0]}" / "meta" / "claw_relabel.json").read_text())
            assert relabel["lam"]["config"]["objective"] == row
            assert relabel["latent_unit_norm"] == (row == "claw")
            bc = json.loads((out / "train" / f"bc_{row}_{TASK}_s{seeds[0]}" / "checkpoints/last/pretrained_model/config.json").read_text())
            assert bc["type"] == "claw_latent_bc" and bc["unit_norm"] == (row == "claw")
    assert all(st["status"] == "ran" for st in report["stages"]) and len(report["stages"]) == N_STAGES
    md = (out / "report.md").read_text()
    table = md.split("## Table 1")[1].split("###")[0]
    assert "| Method | Crafter Wood Harvest (%) | Crafter Avg. Wood |" in table
    for row, title in (("random", "Random"), ("lapo", "LAPO"), ("adaworld", "AdaWorld"), ("claw", "CLAW")):
        paper = PAPER_TABLE1[row]
        assert f"| {title} (paper) | {paper['greedy_wood']:.1f} | {paper['greedy_wood_mean']:.2f} |" in table
        ours = report["cells"][row]
        assert f"| {title} (ours) | {ours['greedy_wood']['mean']:.1f}" in table
    assert "### Per seed" in md and "### Stages" in md and "## Table 1" in proc.stdout


@pytest.mark.slow
def test_quick_table1_resumes(quick_run):
    out, _ = quick_run
    first = json.loads((out / "report.json").read_text())
    again = run_cli([*CMD, f"--output_dir={out}"], timeout=900)
    report = json.loads((out / "report.json").read_text())
    assert all(st["status"] == "skipped" for st in report["stages"])
    assert len(re.findall(r"\] .* \.\.\. skipped", again.stdout)) == N_STAGES
    assert report["cells"] == first["cells"]
    refused = run_cli([*CMD, "--bc_steps=3", f"--output_dir={out}"], check=False, timeout=900)
    assert refused.returncode == 2 and "other settings" in refused.stderr


def test_bad_table1_flags_are_clear_errors(tmp_path):
    proc = run_cli([*CMD[:3], "--envs=procgen_jumper", f"--output_dir={tmp_path / 'x'}"], check=False, timeout=900)
    assert proc.returncode == 2 and "Table 1 takes tasks" in proc.stderr and not (tmp_path / "x").exists()
    proc = run_cli([*CMD[:3], "--baseline_seeds=[1]", f"--output_dir={tmp_path / 'x'}"], check=False, timeout=900)
    assert proc.returncode == 2 and "--baseline_seeds: not a setting of --table=1" in proc.stderr


def test_dry_run_builds_the_stages_of_any_task_subset(tmp_path):
    """Crafter's lookup set serves both its tasks and is recorded from the long Greedy Wood play, even
    when only Single Wood is asked for; every OGBench task has its own expert video and lookup set."""
    proc = run_cli([*CMD[:3], "--envs=single_wood,open_drawer", "--dry_run", f"--output_dir={tmp_path / 'x'}"],
                   timeout=900)
    names = re.findall(r"^\[\d+/(\d+)\] (\S+):", proc.stdout, flags=re.M)
    stages = [n for _, n in names]
    assert {total for total, _ in names} == {str(len(stages))}
    assert [n for n in stages if n.startswith("record_")] == [
        "record_lam_crafter", "record_lam_ogbench_scene", "record_expert_single_wood", "record_expert_open_drawer",
        "record_lookup_crafter", "record_lookup_open_drawer"]
    assert len(stages) == 6 + 2 + 2 * len(TABLE1_LAM_ROWS) * len(PRESET.seeds) + 3 * 2 * len(TABLE1_LAM_ROWS) * len(PRESET.seeds)
    assert not any("greedy_wood" in n for n in stages)
    lookup = proc.stdout.split("record_lookup_crafter:")[1].split("\n[")[0]
    assert "--mode=lookup" in lookup and "--task=greedy_wood" in lookup
    ogbench = proc.stdout.split("record_lookup_open_drawer:")[1].split("\n[")[0]
    assert "--task=open_drawer" in ogbench and "--render=flat" in ogbench and not (tmp_path / "x").exists()
