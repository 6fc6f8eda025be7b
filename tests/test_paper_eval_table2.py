"""`claw-paper-eval --table=2 --preset=quick` end to end on one env (every real command), then resume."""

from __future__ import annotations

import json
import re

import pytest
from conftest import run_cli

from claw_pipeline.common.latent_spaces import SPACES
from claw_pipeline.paper_eval.table2.presets import PLAN_SEED, TABLE2_ROWS, get_table2_preset
from claw_pipeline.paper_eval.table2.report import PAPER_TABLE2, ROWS

ENV = "procgen_jumper"
PROBLEMS = get_table2_preset("quick").problems
N_STAGES = 2 + 4 + len(TABLE2_ROWS)  # two recordings, four trainings (AdaWorld has two stages), a plan per row


def _args(out, *extra):
    return ["claw-paper-eval", "--table=2", "--preset=quick", f"--envs={ENV}", f"--output_dir={out}", *extra]


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper_eval_t2") / "t2"
    proc = run_cli(_args(out), timeout=1800)
    return out, proc


@pytest.mark.slow
def test_quick_table2_has_every_cell_measured(quick_run):
    out, proc = quick_run
    report = json.loads((out / "report.json").read_text())
    assert report["table"] == 2 and report["envs"] == [ENV] and report["rows"] == list(ROWS)
    seeds = None
    for row in ROWS:
        cell = report["cells"][row][ENV]
        # Measured: the cell is what claw-plan wrote (the random row: the CLAW run's random baseline).
        plan_dir = out / "plans" / f"{'claw' if row == 'random' else row}_{ENV}"
        summary = json.loads((plan_dir / "summary.json").read_text())
        arm = "random" if row == "random" else "claw"
        for key in ("success_rate", "sem", "successes", "n", "closer_than_start", "mean_final_mse"):
            assert cell[key] == summary[arm][key], (row, key)
        assert cell["n"] == PROBLEMS and 0.0 <= cell["success_rate"] <= 1.0 and cell["sem"] is not None
        results = [json.loads(x) for x in (plan_dir / "results.jsonl").read_text().splitlines()]
        assert cell["successes"] == sum(r[arm]["success"] for r in results)
        if row != "random":
            # Each row planned with its own checkpoint, in its own latent space, on the same problems.
            assert summary["objective"] == row and cell["latent_space"] == SPACES[row]
            assert summary["settings"]["checkpoint"].endswith(f"train/{row}_{ENV}/checkpoints/last/pretrained_model")
            assert report["paper"][row][ENV] == PAPER_TABLE2[row][ENV]
            problem_seeds = [r["seed"] for r in results]
            assert seeds is None or problem_seeds == seeds
            seeds = problem_seeds
            assert ("random" in results[0]) == (row == "claw")
    # Problem k from seed PLAN_SEED + k (or its redraws, PLAN_SEED + k + 1,000,003 · attempt).
    assert all((s - PLAN_SEED - k) % 1_000_003 == 0 for k, s in enumerate(seeds))
    # AdaWorld's planning checkpoint is stage 2, trained on stage 1's frozen LAM.
    cfg = json.loads((out / "train" / f"adaworld_{ENV}" / "checkpoints/last/pretrained_model/config.json").read_text())
    assert cfg["objective"] == "adaworld" and cfg["adaworld_stage"] == 2 and f"adaworld_s1_{ENV}" in cfg["lam_path"]
    data = report["data"][ENV]
    assert data["train"]["seeds"].startswith("0-") and data["lookup"]["seeds"].startswith("100000-")
    assert all(st["status"] == "ran" for st in report["stages"]) and len(report["stages"]) == N_STAGES
    # The markdown: the paper's layout, our row and the paper's row per method, the random row.
    md = (out / "report.md").read_text()
    table = md.split("## Table 2")[1].split("###")[0]
    assert "| Method | Jumper |" in table
    for row, title in (("lapo", "LAPO"), ("adaworld", "AdaWorld"), ("claw", "CLAW"), ("random", "Random plan")):
        c = report["cells"][row][ENV]
        assert (f"| {title} (ours) | {100 * c['success_rate']:.1f} ± {100 * c['sem']:.1f} % (n={PROBLEMS}) |"
                in table), title
        if row != "random":
            assert f"| {title} (paper) | {PAPER_TABLE2[row][ENV]:.2f} % |" in table
    assert "### Protocol" in md and "### Stages" in md and "## Table 2" in proc.stdout


@pytest.mark.slow
def test_quick_table2_resumes(quick_run):
    out, _ = quick_run
    first = json.loads((out / "report.json").read_text())
    again = run_cli(_args(out), timeout=900)
    report = json.loads((out / "report.json").read_text())
    assert all(st["status"] == "skipped" for st in report["stages"])
    assert len(re.findall(r"\] .* \.\.\. skipped", again.stdout)) == N_STAGES
    assert report["cells"] == first["cells"]
    refused = run_cli(_args(out, "--problems=4"), check=False, timeout=900)
    assert refused.returncode == 2 and "other settings" in refused.stderr


def test_table2_dry_run_and_bad_flags(tmp_path):
    proc = run_cli(_args(tmp_path / "x", "--dry_run"), timeout=300)
    lines = proc.stdout.splitlines()
    assert sum(1 for x in lines if x.startswith("[")) == N_STAGES
    stage2 = next(x for x in lines if "--output_dir=" in x and f"train/adaworld_{ENV}" in x)
    assert f"--policy.lam_path={tmp_path / 'x' / 'train' / f'adaworld_s1_{ENV}'}" in stage2
    plans = [x for x in lines if "claw-plan" in x and "$" in x]
    assert len(plans) == len(TABLE2_ROWS) and all(f"--seed={PLAN_SEED}" in x for x in plans)
    assert not (tmp_path / "x").exists()
    bad = run_cli(_args(tmp_path / "y", "--seeds=[1,2]"), check=False, timeout=300)
    assert bad.returncode == 2 and "claw-paper-eval: error: --seeds" in bad.stderr
    bad = run_cli(_args(tmp_path / "y", "--envs=ogbench_scene"), check=False, timeout=300)
    assert bad.returncode == 2 and "non-empty subset" in bad.stderr
    bad = run_cli(_args(tmp_path / "y", "--baseline_seeds=[1]"), check=False, timeout=300)
    assert bad.returncode == 2 and "--baseline_seeds: not a setting of --table=2" in bad.stderr
