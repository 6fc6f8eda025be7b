"""`claw-paper-eval --table=7 --preset=quick` end to end on one env (every real command), then resume."""

from __future__ import annotations

import json
import math
import re

import pytest
from conftest import run_cli

from claw_pipeline.common.checks import CKPT
from claw_pipeline.paper_eval.table7.presets import (
    EVAL_SEED,
    TABLE7_BASELINE_ROWS,
    TABLE7_PAPER_ROWS,
    TABLE7_ROWS,
    get_table7_preset,
)
from claw_pipeline.paper_eval.table7.report import PAPER_TABLE7

ENV = "procgen_jumper"
SEEDS = get_table7_preset("quick").seeds
BASELINE_SEEDS = get_table7_preset("quick").baseline_seeds
ROW_SEEDS = {row: BASELINE_SEEDS if row in TABLE7_BASELINE_ROWS else SEEDS for row in TABLE7_ROWS}
# Two recordings, a train + a diagnose per row and seed, and AdaWorld's stage-1 training per seed.
N_STAGES = 2 + sum(2 * len(seeds) for seeds in ROW_SEEDS.values()) + len(BASELINE_SEEDS)


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper_eval") / "t7"
    proc = run_cli(["claw-paper-eval", "--table=7", "--preset=quick", f"--envs={ENV}", f"--output_dir={out}"],
                   timeout=1800)
    return out, proc


@pytest.mark.slow
def test_quick_table7_has_every_cell_measured(quick_run):
    out, proc = quick_run
    report = json.loads((out / "report.json").read_text())
    assert report["table"] == 7 and report["envs"] == [ENV] and report["rows"] == list(TABLE7_ROWS)
    assert set(TABLE7_ROWS) == {"claw", "claw_no_adv", "lapo", "adaworld"}
    for row, seeds in ROW_SEEDS.items():
        cell = report["cells"][row][ENV]
        assert cell["seeds"] == list(seeds)
        for column, key in (("psnr", "psnr_rollout"), ("delta_psnr", "delta_psnr")):
            stats = cell[column]
            assert stats["n"] == len(seeds) and math.isfinite(stats["mean"]) and math.isfinite(stats["std"]), stats
            # Measured: each seed's figure is the one its claw-diagnose run wrote on the held-out video.
            on_disk = [json.loads((out / "diagnostics" / f"{row}_{ENV}_s{s}.json").read_text()) for s in seeds]
            assert stats["scores"] == [d[key] for d in on_disk]
            assert all(d["dataset"] == f"local/t7_{ENV}_heldout" for d in on_disk)
            assert stats["mean"] == pytest.approx(sum(stats["scores"]) / len(seeds))
    assert set(report["paper"]) == set(TABLE7_PAPER_ROWS)
    for row in TABLE7_PAPER_ROWS:
        assert report["paper"][row][ENV] == PAPER_TABLE7[row][ENV]
    # Each baseline is its own objective; AdaWorld's world model was trained on its stage-1 LAM.
    for row, objective in (("lapo", "lapo"), ("adaworld", "adaworld"), ("claw", "claw")):
        for seed in ROW_SEEDS[row]:
            conf = json.loads((out / "train" / f"{row}_{ENV}_s{seed}" / CKPT / "config.json").read_text())
            assert conf["objective"] == objective
    for seed in BASELINE_SEEDS:
        conf = json.loads((out / "train" / f"adaworld_{ENV}_s{seed}" / CKPT / "config.json").read_text())
        assert conf["lam_path"] == str(out.resolve() / "train" / f"adaworld_s1_{ENV}_s{seed}" / CKPT)
    # Held-out video from other seeds than the training video.
    data = report["data"][ENV]
    assert data["train"]["seeds"].startswith("0-") and data["eval"]["seeds"].startswith(f"{EVAL_SEED}-")
    assert all(st["status"] == "ran" for st in report["stages"]) and len(report["stages"]) == N_STAGES
    # The markdown: the paper's layout, our row and the paper's row for each method, seeds and spread.
    md = (out / "report.md").read_text()
    table = md.split("## Table 7")[1].split("###")[0]
    assert "| Method | Jumper PSNR↑ | Jumper ΔPSNR↑ |" in table
    for row, title in (("claw", "CLAW"), ("claw_no_adv", "CLAW No-Adv")):
        paper = PAPER_TABLE7[row][ENV]
        assert f"| {title} (paper) | {paper['psnr']:.2f} | {paper['delta_psnr']:.2f} |" in table
        ours = report["cells"][row][ENV]
        assert (f"| {title} (ours) | {ours['psnr']['mean']:.2f} ± {ours['psnr']['std']:.2f} "
                f"| {ours['delta_psnr']['mean']:.2f} ± {ours['delta_psnr']['std']:.2f} |") in table
    for row, title in (("lapo", "LAPO"), ("adaworld", "AdaWorld")):  # one seed at quick: no spread, no paper row
        ours = report["cells"][row][ENV]
        assert f"| {title} (ours) | {ours['psnr']['mean']:.2f} | {ours['delta_psnr']['mean']:.2f} |" in table
        assert f"| {title} (paper)" not in table
    assert str(list(SEEDS)) in table and "held-out" in table
    assert "### Spread and CLAW vs No-Adv" in md and "### Per seed" in md and "paper's training frames" in md
    assert "## Table 7" in proc.stdout


@pytest.mark.slow
def test_quick_table7_resumes(quick_run):
    out, _ = quick_run
    first = json.loads((out / "report.json").read_text())
    again = run_cli(["claw-paper-eval", "--table=7", "--preset=quick", f"--envs={ENV}", f"--output_dir={out}"],
                    timeout=900)
    report = json.loads((out / "report.json").read_text())
    assert all(st["status"] == "skipped" for st in report["stages"])
    assert len(re.findall(r"\] .* \.\.\. skipped", again.stdout)) == N_STAGES
    assert report["cells"] == first["cells"]
    # Other sizes into the same folder are refused, not mixed.
    refused = run_cli(["claw-paper-eval", "--table=7", "--preset=quick", "--claw_steps=3", f"--envs={ENV}",
                       f"--output_dir={out}"], check=False, timeout=900)
    assert refused.returncode == 2 and "other settings" in refused.stderr
    repeated = run_cli(["claw-paper-eval", "--table=7", "--preset=quick", "--baseline_seeds=[5,5]", f"--envs={ENV}",
                        f"--output_dir={out}"], check=False, timeout=900)
    assert repeated.returncode == 2 and "--baseline_seeds=[5, 5] repeats a seed" in repeated.stderr


def test_bad_table_is_a_clear_error(tmp_path):
    proc = run_cli(["claw-paper-eval", "--table=5", "--preset=quick", f"--output_dir={tmp_path / 'x'}"],
                   check=False, timeout=900)
    assert proc.returncode == 2
    assert "claw-paper-eval: error: --table=5 is not a table claw-paper-eval runs" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "x").exists()
