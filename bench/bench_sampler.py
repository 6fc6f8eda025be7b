"""PF-ODE solvers on a trained CLAW checkpoint: PSNR against network calls, and one MPC-CEM decision.

One run, the same clips and the same initial noise for every solver. Per row: network calls per
frame chunk (counted on the world model, the final denoise included), the c-step prediction
("one-step", one chunk from the true o_i) and a two-chunk autoregressive rollout (the second chunk
from the first chunk's last frame), each as PSNR vs the true frames and vs the 50-step Euler output
of the same noise, the gap to 50-step Euler's PSNR vs the truth, and the time per predicted frame
(CPU time of this thread and wall time). Then one `mpc_cem` decision (64 candidates, horizon 5,
5 iterations, 32 elites; `CLAW.rollout`, chunks of max_actions) per solver, timed in full on the
checkpoint, and extrapolated for the paper preset from one timed world-model call per chunk size.

    OMP_NUM_THREADS=1 HF_HUB_OFFLINE=1 .venv/bin/python bench/bench_sampler.py \\
        --checkpoint outputs/.../pretrained_model --repo_id local/claw_demo_play --root DATASET_DIR
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import torch
import torch.nn.functional as F  # noqa: N812
from lerobot.configs.default import DatasetConfig
from lerobot.configs.policies import PreTrainedConfig

import lerobot_policy_claw  # noqa: F401
from lerobot_claw import build_claw, mpc_cem, network_calls, psnr
from lerobot_policy_claw.diagnose.cli import DiagnoseConfig, _dataset, _load_policy

ROWS = [("euler", 50), ("euler", 20), ("euler", 10), ("euler", 9), ("euler", 5),
        ("ddim", 9), ("heun", 4), ("heun", 3), ("dpmpp_2m", 9), ("dpmpp_2m", 5), ("dpmpp_2m", 4)]
MPC_ROWS = [("euler", 50), ("euler", 9), ("heun", 4), ("dpmpp_2m", 9), ("dpmpp_2m", 5)]


class CallCounter:
    def __init__(self, module: torch.nn.Module):
        self.n = 0
        module.register_forward_pre_hook(lambda *_: setattr(self, "n", self.n + 1))


def clocks() -> tuple[float, float]:
    return time.thread_time(), time.perf_counter()


def load(args):
    cfg = DiagnoseConfig(
        dataset=DatasetConfig(repo_id=args.repo_id, root=args.root),
        policy=PreTrainedConfig.from_pretrained(args.checkpoint),
        num_samples=args.num_clips,
    )
    cfg.policy.pretrained_path = Path(args.checkpoint)
    policy, preprocessor = _load_policy(cfg)
    policy.eval()
    c = policy.config.num_action_tokens
    policy.config.num_action_tokens = 2 * c  # clips of 2c transitions: two chunks of c
    try:
        dataset, starts = _dataset(cfg, policy)
    finally:
        policy.config.num_action_tokens = c
    key = policy.image_key
    frames = torch.stack([dataset[i][key] for i in starts])
    if not frames.is_floating_point():
        frames = frames.float() / 255.0
    clip = policy._to_model(preprocessor({key: frames})[key])  # (N, 2c+1, 3, H, W) in [-1, 1]
    return policy, clip, c


@torch.no_grad()
def psnr_table(model, clip, c, seed):
    first, target = clip[:, 0], clip[:, 1:]
    z = model.encode(clip)
    gen = torch.Generator().manual_seed(seed)
    noise = [torch.randn(target[:, :c].shape, generator=gen) for _ in range(2)]
    counter = CallCounter(model.world_model)

    def run(sampler, steps):
        counter.n = 0
        cpu, wall = clocks()
        one = model.predict(first, z[:, :c], steps, noise=noise[0], sampler=sampler)
        two = model.predict(one[:, -1], z[:, c:], steps, noise=noise[1], sampler=sampler)
        cpu2, wall2 = clocks()
        assert counter.n == 2 * network_calls(sampler, steps), (sampler, steps, counter.n)
        per_frame = 1e3 / (2 * c * clip.shape[0])
        return torch.cat([one, two], 1), counter.n // 2, (cpu2 - cpu) * per_frame, (wall2 - wall) * per_frame

    ref, *_ = run("euler", 50)
    ref_one = float(psnr(ref[:, :c], target[:, :c]).mean())
    ref_two = float(psnr(ref, target).mean())
    print(f"{'sampler':<9}{'steps':>6}{'NFE':>5} | {'1-chunk vs true':>15}{'gap':>7}{'vs E50':>8} | "
          f"{'2-chunk vs true':>15}{'gap':>7}{'vs E50':>8} | {'ms/frame cpu':>12}{'wall':>7}")
    for sampler, steps in ROWS:
        out, nfe, cpu_ms, wall_ms = run(sampler, steps)
        p1 = float(psnr(out[:, :c], target[:, :c]).mean())
        p2 = float(psnr(out, target).mean())
        r1 = float(psnr(out[:, :c], ref[:, :c]).mean().clamp(max=99))
        r2 = float(psnr(out, ref).mean().clamp(max=99))
        print(f"{sampler:<9}{steps:>6}{nfe:>5} | {p1:>15.2f}{p1 - ref_one:>+7.2f}{r1:>8.1f} | "
              f"{p2:>15.2f}{p2 - ref_two:>+7.2f}{r2:>8.1f} | {cpu_ms:>12.2f}{wall_ms:>7.2f}")
    copy = float(psnr(first[:, None].expand_as(target[:, :c]), target[:, :c]).mean())
    print(f"copy o_i (1 chunk): {copy:.2f} dB")


def time_mpc(model, obs, goal, sampler, steps, seed):
    def rollout_fn(o, z):
        return model.rollout(o, z, steps, generator=None, sampler=sampler)

    counter = CallCounter(model.world_model)
    cpu, wall = clocks()
    with torch.no_grad():
        mpc_cem(rollout_fn, obs, goal, horizon=5, num_samples=64, num_elites=32, iterations=5,
                latent_dim=model.lam.latent_dim, generator=torch.Generator().manual_seed(seed))
    cpu2, wall2 = clocks()
    return cpu2 - cpu, wall2 - wall, counter.n


@torch.no_grad()
def paper_call_seconds(batch: int) -> dict[int, float]:
    """CPU seconds of one world-model call of the paper preset, per chunk size, at `batch` (timed once)."""
    model = build_claw("paper").eval()
    out = {}
    for c in (4, 1):
        x = torch.randn(batch, c, 3, 64, 64)
        z = F.normalize(torch.randn(batch, c, 32), dim=-1)
        cond, t = torch.randn(batch, 3, 64, 64), torch.full((batch,), 0.5)
        cpu, _ = clocks()
        model.world_model(x, t, z, cond)
        out[c] = time.thread_time() - cpu
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--repo_id", required=True)
    ap.add_argument("--root", required=True)
    ap.add_argument("--num_clips", type=int, default=64)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--paper_batch", type=int, default=2, help="batch of the timed paper-preset call (0 = skip)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    policy, clip, c = load(args)
    model = policy.model
    print(f"checkpoint {args.checkpoint} (step {int(policy.train_step)}, {model.lam.image_size}² frames, "
          f"c={c}, prediction={model.prediction}, target={model.target}); {clip.shape[0]} clips of {args.repo_id}, "
          f"threads {torch.get_num_threads()}")
    psnr_table(model, clip, c, args.seed)

    obs, goal = clip[0, 0], clip[-1, -1]
    print("\nMPC-CEM decision (64 candidates x horizon 5 x 5 iterations; rollout chunks of "
          f"{model.max_actions}): measured in full on the checkpoint")
    print(f"{'sampler':<9}{'steps':>6}{'NFE/chunk':>10}{'WM calls':>9}{'cpu s':>8}{'wall s':>8}")
    chunks = [min(model.max_actions, 5 - s) for s in range(0, 5, model.max_actions)]
    for sampler, steps in MPC_ROWS:
        cpu, wall, calls = time_mpc(model, obs, goal, sampler, steps, args.seed)
        assert calls == 5 * len(chunks) * network_calls(sampler, steps)
        print(f"{sampler:<9}{steps:>6}{network_calls(sampler, steps):>10}{calls:>9}{cpu:>8.2f}{wall:>8.2f}")
    if args.paper_batch:
        sec = paper_call_seconds(args.paper_batch)
        scale = 64 / args.paper_batch
        per_iter = sum(sec[k] for k in chunks) * scale  # one call per chunk at 64 candidates
        print(f"\npaper preset (64², 46 M-param world model, random weights): one call at batch {args.paper_batch} "
              f"took {sec[4]:.2f} s (chunk of 4) / {sec[1]:.2f} s (chunk of 1) CPU; extrapolated linearly to batch 64 "
              f"and x 5 iterations x NFE (not run in full):")
        for sampler, steps in MPC_ROWS:
            est = 5 * network_calls(sampler, steps) * per_iter
            print(f"  {sampler:<9}{steps:>4} steps: {est / 60:>8.1f} CPU min per decision ({est / 3600:.2f} h)")


if __name__ == "__main__":
    main()
