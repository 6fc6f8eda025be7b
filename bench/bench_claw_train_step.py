"""Train-step speed of CLAW (LAM + U-ViT, both passes, backward, AdamW) as a share of matmul peak.

For each preset and precision it times one full training step and divides the model's FLOPs by the
step time; the result is printed as a ratio of a square matmul's throughput measured in the same
process (bf16 and fp32), so the figure says how close the model runs to what the chip can do.

    .venv/bin/python bench/bench_claw_train_step.py            # paper + small, fp32 + bf16, ~minutes
    .venv/bin/python bench/bench_claw_train_step.py --quick    # one timed step each, smaller peak probe
    .venv/bin/python bench/bench_claw_train_step.py --presets small --dtypes bf16 --batch-size 32

FLOPs are counted analytically (see `forward_flops`): 2·m·k·n per linear layer, 4·q·k·d per
attention for the keys each query actually attends in the block-sparse U-ViT attention, and a
training step = 3x forward (backward ≈ 2x forward). Element-wise work (norms, GELU, softmax, AdamW)
is not counted: it is overhead the ratio is meant to expose. torch.utils.flop_counter's count of the
same step is printed as a cross-check (1.00 when attention runs as bmm + softmax, the CPU training
default; below 1 where a fused SDPA kernel it cannot see runs instead).
"""

from __future__ import annotations

import argparse
import statistics
import time
from contextlib import nullcontext

import torch
from torch.utils.flop_counter import FlopCounterMode

from lerobot_claw import PRESETS, build_claw, keep_freed_memory


def matmul_peak(dtype: torch.dtype, device: str, n: int, seconds: float) -> tuple[float, int]:
    """FLOP/s of a square matmul in `dtype`, best of repeated timings over ~`seconds`, and its size.

    The size doubles from 256 up to `n` while one matmul of the next size would still fit in an
    eighth of `seconds`: a CPU with no bf16 units (an AMD EPYC without AVX512-BF16 runs a 2048^3 bf16
    matmul at well under 1 GFLOP/s, i.e. minutes per call) is measured at a size it can finish,
    instead of spending the whole run on the probe. Where the chip is fast the full `n` is used.
    """
    size = 256
    while True:
        a = torch.randn(size, size, device=device).to(dtype)
        b = torch.randn(size, size, device=device).to(dtype)
        a @ b  # warm-up (kernel selection, first-touch pages)
        sync(device)
        t0 = time.perf_counter()
        a @ b
        sync(device)
        one = time.perf_counter() - t0
        if size >= n or one * 8 * 8 > seconds:
            break
        size *= 2
    best, end = one, time.perf_counter() + seconds
    while time.perf_counter() < end:
        sync(device)
        t0 = time.perf_counter()
        a @ b
        sync(device)
        best = min(best, time.perf_counter() - t0)
    return 2 * size**3 / best, size


def sync(device: str) -> None:
    if device == "cuda":
        torch.cuda.synchronize()


def block_flops(tokens: int, dim: int, attended_pairs: int) -> float:
    """One pre-norm block: QKV + proj + MLP(4x) linears = 24·T·d², attention = 4·pairs·d."""
    return 24 * tokens * dim**2 + 4 * attended_pairs * dim


def forward_flops(cfg: dict, batch: int, c: int, adversarial: bool = True) -> float:
    """Forward FLOPs of CLAW.training_loss on a (batch, c+1) clip for the preset `cfg`."""
    n = (cfg["image_size"] // cfg["patch_size"]) ** 2
    patch_dim = cfg["patch_size"] ** 2 * 3
    # LAM: batch·c pairs, 1 + 2N tokens, dense attention.
    d, t = cfg["lam_dim"], 1 + 2 * n
    lam = (
        cfg["lam_depth"] * block_flops(t, d, t * t)
        + 2 * 2 * n * patch_dim * d
        + 2 * (d * d + d * cfg["latent_dim"])
    )
    lam *= batch * c
    # U-ViT pass: prefix P = 1 + c (+ N with o_i), c frames of N noisy tokens.
    d, depth = cfg["wm_dim"], cfg["wm_depth"]

    def wm_pass(with_cond: bool) -> float:
        p = 1 + c + (n if with_cond else 0)
        length = p + c * n
        pairs = p * p + c * n * (p + n)  # keys each query attends in the block-sparse attention
        blocks = (depth + 1) * block_flops(length, d, pairs) + (depth // 2) * 2 * length * 2 * d * d
        embed = 2 * (c * n + (n if with_cond else 0)) * patch_dim * d + 2 * c * cfg["latent_dim"] * d
        time_mlp = 2 * 2 * d * 4 * d
        out = 2 * c * n * d * patch_dim + 2 * c * 9 * 3 * 3 * cfg["image_size"] ** 2
        return batch * (blocks + embed + time_mlp + out)

    return lam + wm_pass(True) + (wm_pass(False) if adversarial else 0.0)


def time_train_step(preset: str, batch: int, device: str, dtype: str, steps: int, seed: int = 0):
    """Returns (step seconds list, flop-counter FLOPs of one step) for one preset/precision."""
    torch.manual_seed(seed)
    model = build_claw(preset).to(device)
    cfg = PRESETS[preset]
    c, size = cfg["max_actions"], cfg["image_size"]
    frames = torch.rand(batch, c + 1, 3, size, size, device=device) * 2 - 1
    fused = device == "cuda" or hasattr(torch, "_fused_adamw_")
    opt = torch.optim.AdamW(model.parameters(), lr=3e-4, weight_decay=0.03, betas=(0.99, 0.99), fused=fused)
    amp = torch.autocast(device, dtype=torch.bfloat16) if dtype == "bf16" else nullcontext()

    def step() -> None:
        with amp:
            loss = model.training_loss(frames, delta=0.5)["loss"]
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    with FlopCounterMode(display=False) as counter:
        step()  # also the warm-up
    times = []
    for _ in range(steps):
        sync(device)
        t0 = time.perf_counter()
        step()
        sync(device)
        times.append(time.perf_counter() - t0)
    return times, counter.get_total_flops()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="1 timed step, small peak probe, small batches")
    parser.add_argument("--presets", nargs="+", default=["paper", "small"], choices=sorted(PRESETS))
    parser.add_argument("--dtypes", nargs="+", default=["fp32", "bf16"], choices=["fp32", "bf16"])
    parser.add_argument("--devices", nargs="+", default=None, help="default: cpu, plus cuda when available")
    parser.add_argument(
        "--batch-size", type=int, default=None, help="default: paper 4 / small 32 (quick: 1 / 8); x8 on cuda"
    )
    parser.add_argument(
        "--steps", type=int, default=None, help="timed steps after one warm-up, best reported (default 5, quick 1)"
    )
    parser.add_argument(
        "--threads", type=int, default=None, help="torch.set_num_threads (default: torch's choice)"
    )
    parser.add_argument(
        "--default-malloc",
        action="store_true",
        help="leave glibc malloc at its defaults (by default the bench calls lerobot_claw.keep_freed_memory)",
    )
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    kept = False if args.default_malloc else keep_freed_memory()
    print(f"glibc malloc keeps freed memory: {kept}" + ("" if kept or args.default_malloc else " (not glibc)"))
    steps = args.steps or (1 if args.quick else 5)
    devices = args.devices or (["cpu", "cuda"] if torch.cuda.is_available() else ["cpu"])
    rows = []
    for device in devices:
        probe_n = 2048 if args.quick and device == "cpu" else (4096 if device == "cpu" else 8192)
        probe_s = 1.0 if args.quick else 3.0
        probed = {
            d: matmul_peak(dt, device, probe_n, probe_s)
            for d, dt in (("bf16", torch.bfloat16), ("fp32", torch.float32))
        }
        peaks = {d: rate for d, (rate, _) in probed.items()}
        print(f"[{device}] matmul peak: bf16 {peaks['bf16'] / 1e9:.1f} GFLOP/s at {probed['bf16'][1]}^3, "
              f"fp32 {peaks['fp32'] / 1e9:.0f} GFLOP/s at {probed['fp32'][1]}^3"
              f"  (threads={torch.get_num_threads()})", flush=True)  # fmt: skip
        for preset in args.presets:
            # Paper batch 4: the fastest per sample on 2 cores (2: 0.44, 3: 0.47, 4: 0.50, 8: 0.34 of the peak).
            default_batch = {"paper": 1 if args.quick else 4, "small": 8 if args.quick else 32}[preset]
            batch = args.batch_size or default_batch * (8 if device == "cuda" else 1)
            cfg = PRESETS[preset]
            flops = 3 * forward_flops(cfg, batch, cfg["max_actions"])
            for dtype in args.dtypes:
                times, counted = time_train_step(preset, batch, device, dtype, steps)
                best = min(times)
                rate = flops / best
                rows.append((device, preset, dtype, batch, best, statistics.median(times), rate,
                             rate / peaks["bf16"], rate / peaks["fp32"], counted / flops))  # fmt: skip
                print(
                    f"  {preset:5s} {dtype} batch {batch}: {best:.2f} s/step, {rate / 1e9:.0f} GFLOP/s",
                    flush=True,
                )
        # Probe again after the model runs: the machine may be shared, so report the larger peak.
        for d, dt in (("bf16", torch.bfloat16), ("fp32", torch.float32)):
            again, _ = matmul_peak(dt, device, probe_n, probe_s)
            if again > peaks[d]:
                print(
                    f"[{device}] {d} peak re-measured higher: {again / 1e9:.0f} GFLOP/s; ratios below use it"
                )
                for i, r in enumerate(rows):
                    if r[0] == device:
                        scale = peaks[d] / again
                        rows[i] = (
                            (*r[:7], r[7] * scale, r[8], r[9])
                            if d == "bf16"
                            else (*r[:8], r[8] * scale, r[9])
                        )
                peaks[d] = again
    print()
    print(
        "| device | preset | precision | batch | step s (best) | step s (median) | model GFLOP/s | / bf16 peak | / fp32 peak | flop_counter / analytic |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for device, preset, dtype, batch, best, med, rate, rb, rf, fc in rows:
        print(
            f"| {device} | {preset} | {dtype} | {batch} | {best:.3f} | {med:.3f} | {rate / 1e9:.0f} | {rb:.2f} | {rf:.2f} | {fc:.2f} |"
        )


if __name__ == "__main__":
    main()
