#!/usr/bin/env bash
# bench/gpu_check.sh: the prepared GPU check of CLAW (issue 10, item 5). One script, no downloads,
# sized for <= 8 min on one H100:
#
#   1. records play in the simulator: ur5e + hand, action-free (training data, merged as claw-demo
#      merges it), and a held-out ur5e play set with --record_actions=true on seeds no preset uses
#      (950,000+; the demo's probe play starts at 900,000, its training play at 100,000 / 200,000);
#   2. meanwhile (the recorders use CPU cores, the bench the GPU) prints the paper preset's bf16
#      train-step MFU: model FLOP/s / the bf16 matmul peak measured in the same process
#      (bench/bench_claw_train_step.py, CUDA-synchronised timing);
#   3. trains `lerobot-train --policy.type=claw` at 64x64 with the CPU recipe's flags
#      (PRESETS["cpu"].claw_args, read at run time) and larger widths / steps / batch; the No-Adv.
#      twin (--policy.adversarial=false, everything else equal) trains at the same time on the same GPU;
#   4. runs claw-diagnose on the held-out play for both and prints the CPU recipe's meters: action
#      probe R² dx/dy/dz and mean, pixel anchor, leakage probe, ΔPSNR, effective rank, leakage PSNR.
#
#   bench/gpu_check.sh [OUT] [--tiny]      # OUT defaults to /tmp/claw-gpu-check
#   GPU_CHECK_TINY=1 bench/gpu_check.sh    # every stage shrunk to seconds on CPU (the test suite's run)
#
# Everything goes under OUT (datasets/, train/, diagnostics/, logs/, summary.json; a rerun starts
# over). Env overrides: GPU_CHECK_DEVICE (cuda | cpu), GPU_CHECK_STEPS, GPU_CHECK_BATCH,
# GPU_CHECK_EPISODES (per training embodiment), GPU_CHECK_PAIR=0 (no No-Adv. twin),
# GPU_CHECK_TRAIN_CAP_S (wall cap of the training stage), GPU_CHECK_EXTRA_ARGS (appended to the
# claw flags), GPU_CHECK_BIN (folder of the CLIs; default the repo's .venv/bin, else PATH).
set -euo pipefail

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
OUT=""
TINY="${GPU_CHECK_TINY:-0}"
for arg in "$@"; do
  case "$arg" in
    --tiny) TINY=1 ;;
    -h|--help) sed -n '2,25p' "${BASH_SOURCE[0]}"; exit 0 ;;
    -*) echo "gpu_check.sh: unknown flag $arg" >&2; exit 2 ;;
    *) OUT="$arg" ;;
  esac
done
OUT="${OUT:-/tmp/claw-gpu-check}"
mkdir -p "$OUT"
OUT="$(cd "$OUT" && pwd)"

BIN="${GPU_CHECK_BIN:-$REPO/.venv/bin}"
tool() { if [[ -x "$BIN/$1" ]]; then echo "$BIN/$1"; else command -v "$1"; fi; }
PY="$(tool python)"
export MUJOCO_GL="${MUJOCO_GL:-egl}" HF_HUB_OFFLINE=1 HF_DATASETS_OFFLINE=1 TOKENIZERS_PARALLELISM=false

if [[ "$TINY" == 1 ]]; then
  DEVICE="${GPU_CHECK_DEVICE:-cpu}"
  EPISODES="${GPU_CHECK_EPISODES:-2}"; PROBE_EPISODES=2; PLAY_STEPS=16; RECORD_SIZE=64  # SVT-AV1 dies (SIGFPE) on 16-px video
  STEPS="${GPU_CHECK_STEPS:-2}"; BATCH="${GPU_CHECK_BATCH:-2}"; WORKERS=0
  TRAIN_CAP_S="${GPU_CHECK_TRAIN_CAP_S:-900}"  # a guard only: on a loaded CPU start-up alone takes minutes
  # The quick preset's sizes at 16 px: the point is that every stage runs and every meter is written.
  SIZE_ARGS=(--policy.image_size=16 --policy.lam_dim=32 --policy.lam_depth=1 --policy.lam_heads=2
             --policy.wm_dim=32 --policy.wm_depth=2 --policy.wm_heads=2 --policy.num_sampling_steps=2
             --policy.diagnostics_freq=0)
  BENCH_ARGS=(--devices "$DEVICE" --presets small --dtypes bf16 --quick --batch-size 1 --steps 1)
  BENCH_PRESET=small
  DIAG_ARGS=(--num_samples=2 --batch_size=2 --num_steps=2 --max_probe_pairs=64)
else
  DEVICE="${GPU_CHECK_DEVICE:-cuda}"
  # Sizes for ~5 min of training on one H100 (no GPU was lent while writing this, so the numbers are
  # estimates, and GPU_CHECK_TRAIN_CAP_S keeps the stage inside the 8-min budget whatever they cost):
  # - 64x64 frames, patch 4 (the paper's and small preset's layout): 256 tokens per frame, where the
  #   arm's ~3 cm per 10 Hz step is ~3 px (below one pixel at the CPU recipe's 16x16).
  # - LAM 192x4, U-ViT 256x6 (4 heads, the small preset's): ~71.5 GFLOP of training per clip at the
  #   recipe's 2 action tokens (the bench's forward_flops x 3), 4.6 TFLOP per batch-64 step, ~0.05 s
  #   at ~100 TFLOP/s (TF32; lerobot-train sets allow_tf32, and trains this policy in fp32). Decoding
  #   64 clips x 3 frames from AV1 video with pyav (12 workers) costs about as much, so a step is
  #   estimated at 0.06-0.1 s with the twin sharing the GPU: 2,500 steps = 2.5-4 min + ~30 s start-up.
  # - Batch 64 and 2,500 steps (the recipe, when this was written: batch 16, 5,000 steps, so 2x its
  #   samples seen, with 4x less gradient noise per step); lr, betas, stride, token layout, target
  #   and every other flag stay the recipe's. (With its fused LAM tokens the LAM costs less than the
  #   bench's separate-token formula counts, so the FLOP figure above is an upper estimate.)
  # - Data: 64 play episodes x 100 frames per embodiment (3.2x the recipe's 20), the probe 16 x 100.
  EPISODES="${GPU_CHECK_EPISODES:-64}"; PROBE_EPISODES=16; PLAY_STEPS=100; RECORD_SIZE=64
  STEPS="${GPU_CHECK_STEPS:-2500}"; BATCH="${GPU_CHECK_BATCH:-64}"; WORKERS=6
  TRAIN_CAP_S="${GPU_CHECK_TRAIN_CAP_S:-300}"
  SIZE_ARGS=(--policy.image_size=64 --policy.lam_dim=192 --policy.lam_depth=4 --policy.lam_heads=4
             --policy.wm_dim=256 --policy.wm_depth=6 --policy.wm_heads=4)
  BENCH_ARGS=(--devices "$DEVICE" --presets paper --dtypes bf16 --steps 5)
  BENCH_PRESET=paper
  DIAG_ARGS=()
fi
PAIR="${GPU_CHECK_PAIR:-1}"
# shellcheck disable=SC2206
EXTRA_ARGS=(${GPU_CHECK_EXTRA_ARGS:-})

rm -rf "$OUT/datasets" "$OUT/train" "$OUT/diagnostics" "$OUT/logs" "$OUT/summary.json" "$OUT/timings.tsv"
mkdir -p "$OUT/datasets" "$OUT/train" "$OUT/diagnostics" "$OUT/logs"
LOGS="$OUT/logs"
T0=$(date +%s.%N)
: > "$OUT/timings.tsv"
STAGE_NAME="" STAGE_T=""
stage() {  # stage NAME: ends the running stage (printing its time) and starts NAME ("" = none)
  local now; now=$(date +%s.%N)
  if [[ -n "$STAGE_NAME" ]]; then
    local dt; dt=$(awk -v a="$STAGE_T" -v b="$now" 'BEGIN { printf "%.1f", b - a }')
    printf '%s\t%s\n' "$STAGE_NAME" "$dt" >> "$OUT/timings.tsv"
    echo "== stage $STAGE_NAME: ${dt} s (total $(awk -v a="$T0" -v b="$now" 'BEGIN { printf "%.1f", b - a }') s)"
  fi
  STAGE_NAME="$1" STAGE_T="$now"
  [[ -z "$1" ]] || echo "== stage $1 ..."
}
elapsed() { awk -v a="$T0" -v b="$(date +%s.%N)" 'BEGIN { printf "%d", b - a }'; }
fail_log() { echo "gpu_check.sh: $1 failed; last lines of $2:" >&2; tail -n 40 "$2" >&2; exit 1; }

echo "gpu_check: out=$OUT tiny=$TINY device=$DEVICE steps=$STEPS batch=$BATCH episodes=$EPISODES pair=$PAIR"

# --- 1 + 2: record play (CPU) while the bench measures the MFU (GPU) -----------------------------
stage record_play_and_mfu
D="$OUT/datasets"
record() {  # record NAME EMBODIMENT EPISODES SEED [extra...]
  local name=$1 emb=$2 n=$3 seed=$4; shift 4
  "$(tool claw-sim-record)" --mode=play --embodiment="$emb" --episodes="$n" --play_steps="$PLAY_STEPS" \
    --image_size="$RECORD_SIZE" --seed="$seed" --repo_id="local/gpu_check_$name" --root="$D/$name" "$@" \
    > "$LOGS/record_$name.log" 2>&1
}
record play_ur5e ur5e "$EPISODES" 100000 & P_UR5E=$!
record play_hand hand "$EPISODES" 200000 & P_HAND=$!
record probe_ur5e ur5e "$PROBE_EPISODES" 950000 --record_actions=true & P_PROBE=$!
"$PY" "$REPO/bench/bench_claw_train_step.py" "${BENCH_ARGS[@]}" > "$LOGS/bench.log" 2>&1 & P_BENCH=$!
wait "$P_UR5E" || fail_log "recording ur5e play" "$LOGS/record_play_ur5e.log"
wait "$P_HAND" || fail_log "recording hand play" "$LOGS/record_play_hand.log"
wait "$P_PROBE" || fail_log "recording the held-out probe play" "$LOGS/record_probe_ur5e.log"
"$(tool lerobot-edit-dataset)" --new_repo_id=local/gpu_check_play --new_root="$D/play" --operation.type=merge \
  --operation.repo_ids="[local/gpu_check_play_ur5e,local/gpu_check_play_hand]" \
  --operation.roots="[$D/play_ur5e,$D/play_hand]" > "$LOGS/merge.log" 2>&1 || fail_log "merging play" "$LOGS/merge.log"
wait "$P_BENCH" || fail_log "the train-step bench" "$LOGS/bench.log"
cat "$LOGS/bench.log"
MFU_ROW=$(grep -E "^\| $DEVICE \| $BENCH_PRESET \| bf16 \|" "$LOGS/bench.log" | tail -n 1 || true)
[[ -n "$MFU_ROW" ]] || fail_log "finding the $DEVICE $BENCH_PRESET bf16 row of the bench" "$LOGS/bench.log"
echo "MFU ($BENCH_PRESET preset, bf16 train step on $DEVICE): $(echo "$MFU_ROW" | awk -F'|' '{ gsub(/ /, "", $9); print $9 }') of the measured bf16 matmul peak"

# --- 3: train (Adv. and, at the same time, No-Adv.) ----------------------------------------------
stage train
# The CPU recipe, read now (it is being tuned): every flag except the ones this check sizes itself.
mapfile -t RECIPE < <("$PY" -c '
import sys
from claw_pipeline.demo.presets import PRESETS
sized = {a.split("=", 1)[0] for a in sys.argv[1:]}
print("\n".join(a for a in PRESETS["cpu"].claw_args if a.split("=", 1)[0] not in sized))
' "${SIZE_ARGS[@]}" "${EXTRA_ARGS[@]}" --policy.adversarial --policy.adversarial_steps)
(( ${#RECIPE[@]} > 0 )) || { echo "gpu_check.sh: could not read PRESETS['cpu'].claw_args" >&2; exit 1; }
echo "CPU recipe flags used: ${RECIPE[*]}"
# Never past the 8-min budget: what is left minus ~80 s for the diagnose stage; checkpoints every
# quarter, so a capped run is diagnosed at its last saved quarter (summary: train_step < steps).
LEFT=$(( 480 - $(elapsed) - 80 ))
CAP=$(( TRAIN_CAP_S < LEFT ? TRAIN_CAP_S : LEFT )); (( CAP >= 30 )) || CAP=30
if [[ "$TINY" == 1 ]]; then CAP="$TRAIN_CAP_S"; fi
SAVE_FREQ=$(( STEPS >= 4 ? STEPS / 4 : STEPS ))
train() {  # train NAME [extra claw flags...]
  local name=$1; shift
  timeout --signal=TERM --kill-after=20 "$CAP" "$(tool lerobot-train)" --policy.type=claw "${RECIPE[@]}" \
    "${SIZE_ARGS[@]}" "${EXTRA_ARGS[@]}" "$@" \
    --dataset.repo_id=local/gpu_check_play --dataset.root="$D/play" --dataset.video_backend=pyav \
    --output_dir="$OUT/train/$name" --steps="$STEPS" --batch_size="$BATCH" --save_freq="$SAVE_FREQ" \
    --log_freq="$(( STEPS >= 20 ? 50 : 1 ))" --num_workers="$WORKERS" --seed=1000 \
    --policy.device="$DEVICE" --policy.push_to_hub=false --wandb.enable=false \
    > "$LOGS/train_$name.log" 2>&1
}
RUNS=(adv)
train adv --policy.adversarial=true --policy.adversarial_steps="$STEPS" & P_ADV=$!
if [[ "$PAIR" == 1 ]]; then
  RUNS+=(no_adv)
  train no_adv --policy.adversarial=false & P_NOADV=$!
fi
RC_ADV=0; wait "$P_ADV" || RC_ADV=$?
RC_NOADV=0; [[ "$PAIR" != 1 ]] || wait "$P_NOADV" || RC_NOADV=$?
for run in "${RUNS[@]}"; do
  rc=$RC_ADV; [[ "$run" == adv ]] || rc=$RC_NOADV
  ckpt="$OUT/train/$run/checkpoints/last/pretrained_model"
  if [[ "$rc" == 124 || "$rc" == 137 ]]; then
    echo "train $run: stopped at the ${CAP}-s cap; diagnosing its last saved checkpoint" >&2
  elif [[ "$rc" != 0 ]]; then
    fail_log "lerobot-train ($run, rc $rc)" "$LOGS/train_$run.log"
  fi
  [[ -f "$ckpt/model.safetensors" ]] || fail_log "lerobot-train ($run): no checkpoint at $ckpt" "$LOGS/train_$run.log"
  echo "$rc" > "$LOGS/train_$run.rc"
done

# --- 4: claw-diagnose on the held-out play with actions ------------------------------------------
stage diagnose
PIDS=()
for run in "${RUNS[@]}"; do
  "$(tool claw-diagnose)" --policy.path="$OUT/train/$run/checkpoints/last/pretrained_model" \
    --policy.device="$DEVICE" --dataset.repo_id=local/gpu_check_probe_ur5e --dataset.root="$D/probe_ur5e" \
    --dataset.video_backend=pyav --output="$OUT/diagnostics/$run.json" "${DIAG_ARGS[@]}" \
    > "$LOGS/diagnose_$run.log" 2>&1 & PIDS+=($!)
done
for i in "${!RUNS[@]}"; do
  wait "${PIDS[$i]}" || fail_log "claw-diagnose (${RUNS[$i]})" "$LOGS/diagnose_${RUNS[$i]}.log"
done
stage ""

# --- summary --------------------------------------------------------------------------------------
"$PY" - "$OUT" "$MFU_ROW" "$DEVICE" "$BENCH_PRESET" "$TINY" "$STEPS" "$BATCH" "$CAP" "${RUNS[@]}" <<'EOF'
import json, math, sys
from pathlib import Path

out, row, device, preset, tiny, steps, batch, cap, *runs = sys.argv[1:]
out = Path(out)
cells = [c.strip() for c in row.strip().strip("|").split("|")]
mfu = {"device": cells[0], "preset": cells[1], "precision": cells[2], "batch": int(cells[3]),
       "step_s_best": float(cells[4]), "step_s_median": float(cells[5]), "model_gflops_per_s": float(cells[6]),
       "mfu_bf16_peak": float(cells[7]), "mfu_fp32_peak": float(cells[8])}

def meters(d):
    ap, pa, lp = d.get("action_probe"), d.get("pixel_anchor"), d.get("leakage_probe")
    if ap is None or pa is None or lp is None:
        sys.exit(f"gpu_check: the diagnose JSON lacks the probe: {d.get('action_probe_note', 'no leakage_probe')}")
    m = {f"action_probe_r2_{k}": ap["r2"].get(k) for k in ("dx", "dy", "dz")}
    m["action_probe_mean_r2_xyz"] = ap["mean_r2_xyz"]
    m.update({f"pixel_anchor_r2_{k}": pa["r2"].get(k) for k in ("dx", "dy", "dz")})
    m["pixel_anchor_mean_r2_xyz"] = pa["mean_r2_xyz"]
    m["leakage_probe_mean_r2"] = lp["mean_r2"]
    m["leakage_probe_pixel_anchor_mean_r2"] = lp["pixel_anchor_mean_r2"]
    for k in ("delta_psnr", "latent_effective_rank", "leakage_psnr", "psnr_rollout", "psnr_random"):
        m[k] = d[k]
    m["train_step"] = d["train_step"]
    m["adversarial_delta"] = d["adversarial_delta"]
    return m

stages = {}
for line in (out / "timings.tsv").read_text().splitlines():
    name, dt = line.split("\t")
    stages[name] = float(dt)
summary = {"tiny": tiny == "1", "device": device, "steps": int(steps), "batch_size": int(batch),
           "train_cap_s": int(cap), "mfu": mfu, "stage_s": stages, "total_s": round(sum(stages.values()), 1),
           "runs": {}}
for run in runs:
    d = json.loads((out / "diagnostics" / f"{run}.json").read_text())
    m = meters(d)
    m["capped"] = (out / "logs" / f"train_{run}.rc").read_text().strip() != "0"
    summary["runs"][run] = m
summary["meters"] = summary["runs"]["adv"]
(out / "summary.json").write_text(json.dumps(summary, indent=2))

fmt = lambda v: "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else (f"{v:+.3f}" if isinstance(v, float) else str(v))
keys = ["action_probe_r2_dx", "action_probe_r2_dy", "action_probe_r2_dz", "action_probe_mean_r2_xyz",
        "pixel_anchor_mean_r2_xyz", "leakage_probe_mean_r2", "leakage_probe_pixel_anchor_mean_r2",
        "delta_psnr", "latent_effective_rank", "leakage_psnr", "train_step", "capped"]
print()
print(f"MFU: {preset} preset, bf16, batch {mfu['batch']} on {device}: {mfu['step_s_best']:.3f} s/step, "
      f"{mfu['model_gflops_per_s']:.0f} GFLOP/s = {mfu['mfu_bf16_peak']:.2f} of the measured bf16 matmul peak")
print("| meter | " + " | ".join(runs) + " |")
print("| --- |" + " --- |" * len(runs))
for k in keys:
    print(f"| {k} | " + " | ".join(fmt(summary["runs"][r][k]) for r in runs) + " |")
print("stage times (s): " + ", ".join(f"{k} {v:.1f}" for k, v in stages.items()) + f"; total {summary['total_s']:.1f}")
print(f"summary: {out / 'summary.json'}")
EOF
