"""Does CLAW learn at CPU scale? Trains `lerobot_claw.CLAW` directly on block-world clips and prints
the learning meters every K steps (no lerobot-train, no dataset files).

Cheap meters (no sampling), on a fixed held-out batch at fixed noise levels t and fixed noise:
- `ev_cond` / `ev_zonly`: ε-MSE with o_i and of the z-only pass (the world model uses o_i when
  ev_cond < ev_zonly).
- `x0@t`: PSNR of the one-step x0 estimate (x_t - σ ε̂) / sqrt(ᾱ) with the true latents, and with
  the latents rolled across the batch (`shuf`): true > shuf means the latents steer the prediction.
- `eps_ratio@t`: std(ε̂) / std(ε) at the highest t (< 1 is the under-estimate that makes the PF-ODE
  blow up).
- latent effective rank / mean cosine of the held-out latents.
At the end, the sampling meters of `lerobot_policy_claw.claw.diagnostics.compute_meters` (PF-ODE
prediction PSNR vs copy-first, delta_psnr, leakage).

    OMP_NUM_THREADS=1 .venv/bin/python experiments/probe_claw_learning.py --steps 600 --eval-every 100
    OMP_NUM_THREADS=1 .venv/bin/python experiments/probe_claw_learning.py --init-scheme vit --variant xavier,pos1

`--copy-test` trains the world model alone on c = 1 with the target frame equal to o_i and a fixed
z: how fast it learns to copy o_i, the first thing CLAW's world model must do.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
import torch
from torch import Tensor

from claw_dataset_tools.synthetic import render_block_world
from lerobot_claw import (
    CLAW,
    VPSDE,
    LatentActionModel,
    UViT,
    adversarial_weight,
    effective_rank,
    probability_flow_sample,
    psnr,
)
from lerobot_claw.metrics import mean_pairwise_cosine
from lerobot_policy_claw.claw.diagnostics import compute_meters


def block_world_clips(
    seed: int, episodes: int, length: int, size: int, c: int, speed: float | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """All (c+1)-frame windows of `episodes` block-world episodes: clips (N, c+1, 3, size, size) in
    [-1, 1] and the true actions of their transitions (N, c, 2), used only by the probe meter."""
    rng = np.random.default_rng(seed)
    clips, actions = [], []
    for _ in range(episodes):
        episode = render_block_world(rng, length, size=size, speed=speed)
        frames = torch.from_numpy(episode.frames).float().permute(0, 3, 1, 2) / 127.5 - 1.0  # (T, 3, H, W)
        acts = torch.from_numpy(episode.actions)  # actions[t] moves frame t to t+1
        clips.extend(frames[i : i + c + 1] for i in range(length - c))
        actions.extend(acts[i : i + c] for i in range(length - c))
    return torch.stack(clips), torch.stack(actions)


@torch.no_grad()
def action_probe_r2(model: CLAW, train: tuple[torch.Tensor, torch.Tensor], held: tuple[torch.Tensor, torch.Tensor]) -> float:
    """R² of a ridge regression from the latents to the true 2-D actions, fit on training clips and
    scored on held-out ones: how much of the real action the latents carry (1 = all, <= 0 = none)."""
    was = model.training
    model.eval()
    zs = [model.encode(x).flatten(0, 1) for x in (train[0], held[0])]
    ys = [y.flatten(0, 1) for y in (train[1], held[1])]
    model.train(was)
    feats = [torch.cat([z, torch.ones(len(z), 1)], dim=1) for z in zs]
    w = torch.linalg.solve(feats[0].T @ feats[0] + 1e-3 * torch.eye(feats[0].shape[1]), feats[0].T @ ys[0])
    resid = (feats[1] @ w - ys[1]).pow(2).sum()
    total = (ys[1] - ys[1].mean(0)).pow(2).sum()
    return float(1 - resid / total)


@torch.no_grad()
def cheap_meters(model: CLAW, clip: torch.Tensor, ts: list[float], seed: int = 0) -> dict[str, float]:
    was = model.training
    model.eval()
    gen = torch.Generator().manual_seed(seed)
    first, x0 = clip[:, 0], clip[:, 1:]
    z = model.encode(clip)
    z_shuf = z.roll(1, dims=0)
    wm, sde = model.world_model, model.sde
    out: dict[str, float] = {}
    cond_l, zonly_l = [], []
    for tv in ts:
        t = torch.full((clip.shape[0],), tv)
        noise = torch.randn(x0.shape, generator=gen)
        x_t = sde.add_noise(x0, t, noise)
        a, s = math.exp(float(sde.log_mean_coeff(t[:1]))), float(sde.sigma(t[:1]))
        eps = wm(x_t, t, z, first)
        eps_shuf = wm(x_t, t, z_shuf, first)
        eps_z = wm(x_t, t, z, None)
        cond_l.append(float((eps - noise).pow(2).mean()))
        zonly_l.append(float((eps_z - noise).pow(2).mean()))

        def x0_psnr(e: torch.Tensor, x_t: torch.Tensor = x_t, s: float = s, a: float = a) -> float:
            return float(psnr(((x_t - s * e) / a).clamp(-1, 1).flatten(0, 1), x0.flatten(0, 1)).mean())

        out[f"x0@{tv}"] = x0_psnr(eps)
        out[f"x0shuf@{tv}"] = x0_psnr(eps_shuf)
        out[f"x0nocond@{tv}"] = x0_psnr(eps_z)
        out[f"eps_ratio@{tv}"] = float(eps.std() / noise.std())
    out["ev_cond"] = sum(cond_l) / len(cond_l)
    out["ev_zonly"] = sum(zonly_l) / len(zonly_l)
    zf = z.flatten(0, 1)
    out["erank"] = float(effective_rank(zf))
    out["cos"] = float(mean_pairwise_cosine(zf))
    model.train(was)
    return out


@torch.no_grad()
def ode_trace(model: CLAW, clip: torch.Tensor, num_steps: int, seed: int = 0) -> str:
    """std of the PF-ODE state x and of ε̂ at a few points of the path (blow-up shows as x std >> 1)."""
    was = model.training
    model.eval()
    first, z = clip[:, 0], model.encode(clip)
    noise = torch.randn(clip[:, 1:].shape, generator=torch.Generator().manual_seed(seed))
    seen: list[tuple[float, float, float]] = []

    def eps_fn(x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        eps = model.world_model(x, t, z, first)
        seen.append((float(t[0]), float(x.std()), float(eps.std())))
        return eps

    x0 = probability_flow_sample(eps_fn, model.sde, noise, num_steps=num_steps)
    model.train(was)
    picks = sorted({0, len(seen) // 4, len(seen) // 2, 3 * len(seen) // 4, len(seen) - 2, len(seen) - 1})
    path = ", ".join(f"t={seen[i][0]:.3f}: x {seen[i][1]:.2f} ε̂ {seen[i][2]:.2f}" for i in picks)
    return f"{path}; final x0 std {float(x0.std()):.2f} (data {float(clip[:, 1:].std()):.2f})"


def sincos_1d_embedding(positions: Tensor, dim: int) -> Tensor:
    """(P,) positions -> (P, dim) [sin | cos] features at geometric frequencies (Transformer/MAE style)."""
    half = dim // 2
    freqs = 1.0 / 10000.0 ** (torch.arange(half, dtype=torch.float32) / max(1, half))
    args = positions.float()[:, None] * freqs[None]
    return torch.cat([torch.sin(args), torch.cos(args)], dim=-1)


def sincos_2d_embedding(grid_size: int, dim: int) -> Tensor:
    """(grid², dim) 2-D sin-cos table for a row-major patch grid: half the channels encode the row,
    half the column (MAE's fixed embedding), so every location has a distinct, unit-scale code."""
    if dim % 4:
        raise ValueError(f"a 2-D sin-cos embedding needs dim divisible by 4, got {dim}")
    coords = torch.arange(grid_size)
    rows = sincos_1d_embedding(coords.repeat_interleave(grid_size), dim // 2)
    cols = sincos_1d_embedding(coords.repeat(grid_size), dim // 2)
    return torch.cat([rows, cols], dim=-1)


def qk_init(model: CLAW, scale: float) -> None:
    """W_q = W_k per head (random orthonormal rows x scale): q·k starts as a scaled similarity of
    the normalised tokens, so tokens with the same positional code attend to each other from step 0
    (the query-key half of mimetic initialisation, Trockman & Kolter 2023)."""
    from lerobot_claw.transformer import Attention

    for mod in model.modules():
        if isinstance(mod, Attention):
            d = mod.proj.in_features
            dh = d // mod.heads
            w = mod.qkv.weight.data  # (3D, D): rows q, k, v
            for h in range(mod.heads):
                basis = torch.linalg.qr(torch.randn(d, dh))[0].T * scale  # (dh, D) orthonormal rows
                w[h * dh : (h + 1) * dh] = basis
                w[d + h * dh : d + (h + 1) * dh] = basis


def vo_init(model: CLAW, scale: float) -> None:
    """W_o W_v = -scale·I (the value-output half of mimetic initialisation): an attention output is
    subtracted from the residual, so a token attending to its same-place twin in the other frame
    carries the difference of the two from step 0."""
    from lerobot_claw.transformer import Attention

    for mod in model.modules():
        if isinstance(mod, Attention):
            d = mod.proj.in_features
            basis = torch.linalg.qr(torch.randn(d, d))[0].T  # (D, D) orthonormal rows, split over heads
            mod.qkv.weight.data[2 * d :] = basis
            mod.proj.weight.data.copy_(-scale * basis.T)


def reinit(model: CLAW, variant: str) -> None:
    """Init ablations (comma-separated, applied in order), used from `--init-scheme vit` to take
    the mimetic scheme apart: `xavier` (xavier-uniform linears, as DiT/MAE), `pos1` (learned
    spatial tables at std 1), `sincos` (spatial tables from 2-D sin-cos), `tpos1` (temporal /
    frame / action tables at std 1), `qk<s>` (W_q = W_k per head, scale s), `vo<s>` (W_o W_v = -s·I).
    `xavier,pos1,qk1,vo` on `vit` is the `mimetic` scheme up to the per-head bases."""
    for v in variant.split(","):
        if v.startswith("qk"):
            qk_init(model, float(v[2:] or 1.0))
        if v.startswith("vo"):
            vo_init(model, float(v[2:] or 1.0))
        for name, mod in model.named_modules():
            if v == "xavier" and isinstance(mod, torch.nn.Linear) and "decoder_pred" not in name:
                torch.nn.init.xavier_uniform_(mod.weight)
        for name, p in model.named_parameters():
            if "pos_spatial" in name:
                if v == "pos1":
                    torch.nn.init.normal_(p, std=1.0)
                elif v == "sincos":
                    n = p.shape[-2]
                    p.data.copy_(sincos_2d_embedding(int(n**0.5), p.shape[-1]).view_as(p))
            if v == "tpos1" and any(k in name for k in ("pos_temporal", "pos_frame", "pos_action")):
                torch.nn.init.normal_(p, std=1.0)


def copy_test(args: argparse.Namespace, model: CLAW) -> None:
    """World model alone, c = 1, target = o_i, z fixed: one-step x0 PSNR at t = 0.1 / 0.3 / 0.6."""
    sde, wm = model.sde, model.world_model
    frames = block_world_clips(args.seed, args.episodes, args.length, args.size, 1)[0][:, 0]
    held = block_world_clips(args.seed + 1000, 2, args.length, args.size, 1)[0][:32, 0]
    opt = torch.optim.AdamW(wm.parameters(), lr=args.lr, betas=tuple(args.betas), weight_decay=args.wd)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: min(1.0, (s + 1) / max(1, args.warmup)))
    gen = torch.Generator().manual_seed(args.seed)
    z = torch.nn.functional.normalize(torch.ones(1, 1, args.latent_dim), dim=-1)

    @torch.no_grad()
    def x0_psnr() -> str:
        out = []
        for tv in (0.1, 0.3, 0.6):
            x0, t = held[:, None], torch.full((len(held),), tv)
            x_t = sde.add_noise(x0, t, torch.randn(x0.shape, generator=torch.Generator().manual_seed(1)))
            a, s = math.exp(float(sde.log_mean_coeff(t[:1]))), float(sde.sigma(t[:1]))
            eps = wm(x_t, t, z.expand(len(held), 1, -1), held)
            out.append(float(psnr(((x_t - s * eps) / a).clamp(-1, 1).flatten(0, 1), x0.flatten(0, 1)).mean()))
        return "/".join(f"{v:.1f}" for v in out)

    start = time.perf_counter()
    for step in range(1, args.steps + 1):
        idx = torch.randint(len(frames), (args.batch,), generator=gen)
        x0, t = frames[idx][:, None], sde.sample_time(args.batch, generator=gen)
        noise = torch.randn(x0.shape, generator=gen)
        eps = wm(sde.add_noise(x0, t, noise), t, z.expand(args.batch, 1, -1), frames[idx])
        loss = torch.nn.functional.mse_loss(eps, noise)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(wm.parameters(), args.clip_grad)
        opt.step()
        sched.step()
        if step % args.eval_every == 0 or step == args.steps:
            print(f"copy step {step:5d} {time.perf_counter() - start:5.0f}s  x0 PSNR t=0.1/0.3/0.6 {x0_psnr()}", flush=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--size", type=int, default=16)
    p.add_argument("--patch", type=int, default=4)
    p.add_argument("--c", type=int, default=2)
    p.add_argument("--lam-dim", type=int, default=48)
    p.add_argument("--lam-depth", type=int, default=2)
    p.add_argument("--wm-dim", type=int, default=64)
    p.add_argument("--wm-depth", type=int, default=2)
    p.add_argument("--heads", type=int, default=4)
    p.add_argument("--latent-dim", type=int, default=32)
    p.add_argument("--steps", type=int, default=400)
    p.add_argument("--eval-every", type=int, default=100)
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--lr", type=float, default=2e-3)
    p.add_argument("--wd", type=float, default=0.03)
    p.add_argument("--betas", type=float, nargs=2, default=(0.99, 0.99))
    p.add_argument("--warmup", type=int, default=50)
    p.add_argument("--clip-grad", type=float, default=10.0, help="lerobot-train's default grad_clip_norm")
    p.add_argument("--no-adversarial", action="store_true")
    p.add_argument("--adversarial-steps", type=int, default=None, help="δ schedule length (default: --steps)")
    p.add_argument("--episodes", type=int, default=8)
    p.add_argument("--copy-test", action="store_true", help="world-model copy test instead of CLAW training")
    p.add_argument("--speed", type=float, default=None, help="block-world pixels per step (default size/16)")
    p.add_argument("--length", type=int, default=40)
    p.add_argument("--eval-clips", type=int, default=32)
    p.add_argument("--ode-steps", type=int, default=50)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--init-scheme", default="mimetic", choices=["mimetic", "vit"], help="the modules' init")
    p.add_argument("--variant", default=None, help="init changes applied on top, comma-separated (see reinit)")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)

    clips = {"length": args.length, "size": args.size, "c": args.c, "speed": args.speed}
    train, train_actions = block_world_clips(args.seed, args.episodes, **clips)
    held_all, held_actions_all = block_world_clips(args.seed + 1000, 4, **clips)
    pick = torch.randperm(len(held_all), generator=torch.Generator().manual_seed(1))[: args.eval_clips]
    held = held_all[pick]
    common = {"image_size": args.size, "patch_size": args.patch, "latent_dim": args.latent_dim, "init": args.init_scheme}
    lam = LatentActionModel(dim=args.lam_dim, depth=args.lam_depth, heads=args.heads, **common)
    wm = UViT(dim=args.wm_dim, depth=args.wm_depth, heads=args.heads, max_actions=max(args.c, 2), **common)
    model = CLAW(lam, wm, VPSDE())
    if args.variant:
        reinit(model, args.variant)
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, betas=tuple(args.betas), weight_decay=args.wd)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: min(1.0, (s + 1) / max(1, args.warmup)))
    if args.copy_test:
        copy_test(args, model)
        return
    adv_steps = args.adversarial_steps or args.steps
    n_params = sum(p.numel() for p in model.parameters())
    print(
        f"train clips {len(train)}, held-out {len(held)}, params {n_params / 1e3:.0f}k, "
        f"adversarial={not args.no_adversarial} (δ over {adv_steps} steps), {vars(args)}"
    )
    ts = [0.3, 0.6, 0.9]

    def report(step: int, logs: dict[str, float], elapsed: float) -> None:
        m = cheap_meters(model, held, ts)
        r2 = action_probe_r2(model, (train, train_actions), (held_all, held_actions_all))
        x0 = " ".join(f"{m[f'x0@{t}']:.1f}/{m[f'x0shuf@{t}']:.1f}/{m[f'x0nocond@{t}']:.1f}" for t in ts)
        print(
            f"step {step:5d} {elapsed:6.0f}s | train cond {logs.get('loss_cond', float('nan')):.4f} "
            f"zonly {logs.get('loss_zonly', float('nan')):.4f} δ {logs.get('delta', 0):.3f} | "
            f"held cond {m['ev_cond']:.4f} zonly {m['ev_zonly']:.4f} | x0 PSNR true/shuf/nocond "
            f"@t={ts}: {x0} | ε̂/ε std@0.9 {m['eps_ratio@0.9']:.2f} | erank {m['erank']:.2f} "
            f"cos {m['cos']:.3f} | action R² {r2:.2f}",
            flush=True,
        )

    start = time.perf_counter()
    gen = torch.Generator().manual_seed(args.seed)
    acc: dict[str, float] = {}
    report(0, {}, 0.0)
    for step in range(1, args.steps + 1):
        idx = torch.randint(len(train), (args.batch,), generator=gen)
        delta = 0.0 if args.no_adversarial else adversarial_weight(step - 1, adv_steps)
        out = model.training_loss(train[idx], delta, adversarial=not args.no_adversarial)
        opt.zero_grad(set_to_none=True)
        out["loss"].backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), args.clip_grad)
        opt.step()
        sched.step()
        for k in ("loss_cond", "loss_zonly"):
            acc[k] = acc.get(k, 0.0) + float(out[k].detach())
        acc["n"] = acc.get("n", 0) + 1
        if step % args.eval_every == 0 or step == args.steps:
            logs = {k: acc[k] / acc["n"] for k in ("loss_cond", "loss_zonly")}
            logs["delta"] = delta
            report(step, logs, time.perf_counter() - start)
            acc = {}
    train_s = time.perf_counter() - start
    t0 = time.perf_counter()
    meters = compute_meters(model, held, args.ode_steps)
    print(
        f"train wall {train_s:.0f}s; PF-ODE meters ({args.ode_steps} steps, {time.perf_counter() - t0:.0f}s):"
    )
    print("  " + ", ".join(f"{k} {v:.3f}" for k, v in meters.items()), flush=True)
    print("PF-ODE path: " + ode_trace(model, held, args.ode_steps), flush=True)


if __name__ == "__main__":
    main()
