"""`claw-demo --quick` end to end (every real command, tiny sizes), then resume behaviour."""

from __future__ import annotations

import json
import math
import re

import pytest
from conftest import run_cli

from claw_pipeline.common.rrd import read_rrd
from claw_pipeline.demo.presets import TASKS, get_preset


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo") / "quick"
    proc = run_cli(["claw-demo", "--quick=true", f"--output_dir={out}"], timeout=1200)
    return out, proc


@pytest.mark.slow
def test_quick_demo_writes_a_full_report(quick_run):
    out, proc = quick_run
    report = json.loads((out / "report.json").read_text())
    md = (out / "report.md").read_text()
    trials = get_preset("quick").eval_episodes
    assert report["layout"] == get_preset("quick").layout == "table"
    for row in ("scratch", "claw_act", "oracle"):
        for task in TASKS:
            cell = report["table3"][row][task]
            # Measured: one score per lerobot-eval trial, each a valid stage count.
            assert cell["n"] == trials and len(cell["scores"]) == trials
            # Each score is a whole number of stages (0/1, Push-Cover 0-3); the mean is theirs.
            stages = range((3 if task == "push_and_cover_duck" else 1) + 1)
            assert all(s in stages for s in cell["scores"]), cell
            assert cell["mean"] == sum(cell["scores"]) / trials, cell
            assert math.isfinite(cell["mean"]) and math.isfinite(cell["std"])
            eval_info = json.loads((out / "eval" / f"{row}_{task}" / "eval_info.json").read_text())
            assert cell["scores"] == eval_info["per_task"][0]["metrics"]["sum_rewards"]
            if row != "scratch":  # p-values of both tests against Scratch, in [0, 1] (or None: no spread)
                vs = report["vs_scratch"][row][task]
                for p in (vs["welch"]["p"], vs["permutation"]["p"]):
                    assert p is None or 0.0 <= p <= 1.0, vs
    table = md.split("## Table 3")[1].split("###")[0]
    assert "| Push | Cover | Push-Cover |" in table and table.count(f"n={trials})") == 9
    assert "`table` layouts" in table and "Oracle" in table
    assert "### Against Scratch" in md and "### Per-trial scores" in md
    for key in ("delta_psnr", "leakage_psnr", "latent_effective_rank"):
        assert key in report["diagnostics"], f"claw-diagnose figure {key} missing: {report['diagnostics']}"
    # The action probe on held-out play recorded with its actions, beside the meters.
    probe, anchor = report["action_probe"], report["pixel_anchor"]
    assert list(probe["r2"]) == list(anchor["r2"]) == ["dx", "dy", "dz", "gripper"]
    for value in (probe["mean_r2_xyz"], anchor["mean_r2_xyz"], report["leakage_probe"]["mean_r2"]):
        assert value is not None and math.isfinite(value)
    assert probe["n_test_episodes"] == 1 and probe["n_train_episodes"] == get_preset("quick").probe_play_episodes - 1
    assert "### Action probe" in md and "pixel_anchor R²" in md and "leakage_probe" in md
    assert all(st["status"] == "ran" and st["wall_s"] > 0 for st in report["stages"])
    assert len(report["stages"]) == 35  # the play recorded once, with its actions (docs/reference/claw-demo.md)
    for path in report["paths"].values():
        assert (out / path).exists() or __import__("pathlib").Path(path).exists(), path
    assert "# claw-demo report" in proc.stdout  # printed at the end too
    rec = read_rrd(report["paths"]["rerun recording"])
    for view in ("episode", "imagination", "transfer", "retrieval", "policy"):
        assert any(e.startswith(f"/{view}/") for e in rec), f"view {view} missing from the demo's recording"


@pytest.mark.slow
def test_quick_demo_resumes(quick_run):
    out, _ = quick_run
    first = json.loads((out / "report.json").read_text())
    again = run_cli(["claw-demo", "--quick=true", f"--output_dir={out}"], timeout=300)
    report = json.loads((out / "report.json").read_text())
    assert all(st["status"] == "skipped" for st in report["stages"])
    assert len(re.findall(r"\] .* \.\.\. skipped", again.stdout)) == 35
    assert report["table3"] == first["table3"]
    # An interrupted stage: no marker, a half-written output. Only it is redone.
    (out / ".stages" / "eval_claw_act_cover_duck.json").unlink()
    stale = out / "eval" / "claw_act_cover_duck"
    (stale / "eval_info.json").write_text("{half written")
    run_cli(["claw-demo", "--quick=true", f"--output_dir={out}"], timeout=600)
    report = json.loads((out / "report.json").read_text())
    ran = [st["name"] for st in report["stages"] if st["status"] == "ran"]
    assert ran == ["eval_claw_act_cover_duck"]
    assert json.loads((stale / "eval_info.json").read_text())["per_task"]
