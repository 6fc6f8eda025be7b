"""claw-demo's statistics against Scratch: Welch's t-test and the permutation test (SciPy, through
claw_pipeline.common.stats), on inputs whose answers can be checked by hand, and their place in
report.json / report.md."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from claw_pipeline.common.stats import permutation_test, score_summary, welch_t_test
from claw_pipeline.demo.presets import TASKS
from claw_pipeline.demo.report import (
    build_report,
    compare_to_scratch,
    render_markdown,
)


def test_identical_samples_give_p_one():
    same = [0.0, 1.0, 0.0, 1.0, 1.0]
    w = welch_t_test(same, list(same))
    assert w["t"] == 0.0 and w["p"] == pytest.approx(1.0)
    assert permutation_test(same, list(same))["p"] == pytest.approx(1.0)
    # All-zero rows (a table where nothing learned): no difference, p = 1 for both tests.
    zeros = [0.0] * 20
    assert welch_t_test(zeros, zeros)["p"] == 1.0
    mc = permutation_test(zeros, zeros)
    assert mc["method"] == "monte_carlo" and mc["resamples"] == 10_000 and mc["p"] == 1.0


def test_welch_matches_the_hand_computation():
    # x = [0, 2], y = [3, 5]: variances 2 and 2, se = sqrt(2/2 + 2/2) = sqrt(2), t = -3 / sqrt(2),
    # df = (1 + 1)^2 / (1/1 + 1/1) = 2; Student t with 2 df: P(|T| >= |t|) = 1 - |t| / sqrt(2 + t^2).
    w = welch_t_test([0.0, 2.0], [3.0, 5.0])
    t = -3 / math.sqrt(2)
    assert w["t"] == pytest.approx(t) and w["df"] == pytest.approx(2.0)
    assert w["p"] == pytest.approx(1 - abs(t) / math.sqrt(2 + t * t), rel=1e-10)
    # Unequal variances: x = [1, 2, 3, 4] (var 5/3), y = [2, 4, 6, 8] (var 20/3):
    # se^2 = 5/12 + 20/12 = 25/12, t = -2.5 / sqrt(25/12) = -sqrt(3),
    # df = (25/12)^2 / ((5/12)^2 / 3 + (20/12)^2 / 3) = 625 / 141.666... = 75/17.
    w = welch_t_test([1.0, 2.0, 3.0, 4.0], [2.0, 4.0, 6.0, 8.0])
    assert w["t"] == pytest.approx(-math.sqrt(3)) and w["df"] == pytest.approx(75 / 17)
    assert w["p"] == pytest.approx(0.15158050484530, rel=1e-9)  # scipy.stats.ttest_ind(equal_var=False)


def test_clearly_separated_samples_give_small_p():
    low, high = [0.0] * 10 + [1.0] * 2, [1.0] * 10 + [0.0] * 2
    w = welch_t_test(high, low)
    assert w["t"] > 0 and w["p"] < 0.01
    assert permutation_test(high, low)["p"] < 0.01
    # Exact: [0, 0, 0, 0] vs [1, 1, 1, 1]: of the C(8, 4) = 70 relabellings only the observed split and its
    # mirror reach |difference| = 1, so p = 2/70.
    exact = permutation_test([0.0] * 4, [1.0] * 4)
    assert exact["method"] == "exact" and exact["resamples"] == 70 and exact["p"] == pytest.approx(2 / 70)
    # Constant samples with different means: no spread for Welch, the difference is certain.
    assert welch_t_test([0.0] * 3, [1.0] * 3)["p"] == 0.0
    assert welch_t_test([1.0], [0.0, 1.0])["p"] is None  # n = 1: no variance, no test


def test_permutation_resampling_is_reproducible():
    a = [float(i % 3) for i in range(20)]
    b = [float(i % 2) for i in range(20)]
    first, second = permutation_test(a, b), permutation_test(a, b)
    assert first == second and first["method"] == "monte_carlo" and 0 < first["p"] <= 1


def _eval_info(path: Path, scores: list[float]) -> Path:
    path.mkdir(parents=True)
    info = {"per_task": [{"task_group": "claw_ur5", "task_id": 0, "metrics": {"sum_rewards": scores}}]}
    (path / "eval_info.json").write_text(json.dumps(info))
    return path / "eval_info.json"


def test_report_has_p_values_per_trial_scores_and_the_layout(tmp_path):
    scores = {"scratch": [0.0, 0.0, 1.0, 0.0], "claw_act": [0.0, 1.0, 1.0, 0.0], "oracle": [1.0, 1.0, 1.0, 1.0]}
    infos = {row: {t: _eval_info(tmp_path / f"{row}_{t}", s) for t in TASKS} for row, s in scores.items()}
    report = build_report(preset="quick", tasks=list(TASKS), eval_infos=infos, diagnostics_path=None,
                          stages=[], paths={}, total_wall_s=1.0, layout="table")
    json.dumps(report)
    assert report["layout"] == "table" and set(report["vs_scratch"]) == {"claw_act", "oracle"}
    cell = report["vs_scratch"]["oracle"]["push_duck"]
    assert cell["mean_difference"] == pytest.approx(0.75)
    assert cell["welch"] == welch_t_test(scores["oracle"], scores["scratch"])
    # Pooled: five 1s, three 0s. A relabelling with k ones in the oracle's group differs by |2k - 5| / 4;
    # at least the observed 3/4 for k = 4 (C(5,4) = 5 ways) or k = 1 (C(5,1) C(3,3) = 5): p = 10/70.
    assert cell["permutation"]["method"] == "exact" and cell["permutation"]["p"] == pytest.approx(10 / 70)
    assert "Welch" in report["tests"]["welch"] and "permutation" in report["tests"]["permutation"]
    md = render_markdown(report)
    assert "`table` layouts" in md and "### Against Scratch" in md and "### Per-trial scores" in md
    assert "Welch's t-test" in md and "permutation test" in md
    assert "| Oracle (pretrained on the play's true actions) | Push | 1 1 1 1 |" in md
    assert "Oracle (pretrained on the play's true actions) | +0.75; Welch p" in md
    table = md.split("## Table 3")[1].split("###")[0]
    assert table.count("(SEM") == 9  # three rows x three tasks
    assert compare_to_scratch({"claw_act": {"push_duck": score_summary([1.0, 0.0])}}) == {}
