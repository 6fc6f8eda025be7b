"""bench/gpu_check.sh --tiny: every stage of the prepared GPU check runs on CPU, and the summary JSON
holds every meter of the CPU recipe as a finite number (issue 10, item 5).

Cost: 85 CPU-s in all (78 user + 7 sys; nine child processes, up to four at once), so about a
minute of wall time on the two idle cores. The wall time is not asserted: at load ~10 from other
jobs, under `nice -n 19`, the same run took 789 s (record 170 s, train 206 s, diagnose 411 s). On a CPU
without bf16 units the bench's fixed 2048^3 bf16 peak probe once took 7 of its 8 min (the AMD EPYC: 462
s alone); the probe is now sized to its time budget, and the run takes 57 s there."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "bench" / "gpu_check.sh"

METERS = (
    "action_probe_r2_dx",
    "action_probe_r2_dy",
    "action_probe_r2_dz",
    "action_probe_mean_r2_xyz",
    "pixel_anchor_r2_dx",
    "pixel_anchor_r2_dy",
    "pixel_anchor_r2_dz",
    "pixel_anchor_mean_r2_xyz",
    "leakage_probe_mean_r2",
    "leakage_probe_pixel_anchor_mean_r2",
    "delta_psnr",
    "latent_effective_rank",
    "leakage_psnr",
)
STAGES = ("record_play_and_mfu", "train", "diagnose")


def _finite(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


@pytest.mark.slow
def test_gpu_check_tiny_writes_every_meter(tmp_path):
    out = tmp_path / "gpu-check"
    env = {**os.environ, "GPU_CHECK_BIN": str(Path(sys.executable).parent), "OMP_NUM_THREADS": "1"}
    env.pop("GPU_CHECK_TINY", None)
    t0 = time.perf_counter()
    proc = subprocess.run(
        ["bash", str(SCRIPT), str(out), "--tiny"], cwd=REPO, env=env, capture_output=True, text=True, timeout=1800
    )
    wall = time.perf_counter() - t0
    assert proc.returncode == 0, f"exit {proc.returncode}\n--- stdout ---\n{proc.stdout[-4000:]}\n--- stderr ---\n{proc.stderr[-6000:]}"
    print(f"gpu_check.sh --tiny: {wall:.1f} s wall")

    summary = json.loads((out / "summary.json").read_text())
    assert summary["tiny"] is True and summary["device"] == "cpu"
    mfu = summary["mfu"]
    assert mfu["device"] == "cpu" and mfu["precision"] == "bf16"
    assert _finite(mfu["mfu_bf16_peak"]) and mfu["mfu_bf16_peak"] > 0
    assert _finite(mfu["step_s_best"]) and mfu["step_s_best"] > 0
    for stage in STAGES:
        assert _finite(summary["stage_s"][stage]), stage
    assert set(summary["runs"]) == {"adv", "no_adv"}
    for run, meters in summary["runs"].items():
        bad = {k: meters.get(k) for k in METERS if not _finite(meters.get(k))}
        assert not bad, f"{run}: meters missing or not finite: {bad}"
        assert meters["train_step"] == summary["steps"] and meters["capped"] is False
    assert summary["meters"] == summary["runs"]["adv"]
    assert summary["runs"]["no_adv"]["adversarial_delta"] == 0
    # The held-out probe play was recorded with its actions; the training play without.
    for name, has_action in (("probe_ur5e", True), ("play", False)):
        info = json.loads((out / "datasets" / name / "meta" / "info.json").read_text())
        assert ("action" in info["features"]) is has_action, name
    # What a reader of the log needs: the MFU line, the meter table and the stage times.
    assert "of the measured bf16 matmul peak" in proc.stdout
    assert "| action_probe_mean_r2_xyz |" in proc.stdout
    assert "== stage train:" in proc.stdout
