"""Can 20 demos teach a task at all on these layouts? Behaviour cloning on *privileged* state.

A control for docs/log/2026-12-16-act-scratch.md, "What made scratch learn": it removes perception from
the question.
The scripted teleoperator (`claw_sim.teleop.run_episode`, the same one `claw-sim-record` uses) is
run on the demo seeds 0..N-1 while the probe records, per step, the true scene — end-effector xyz,
gripper closure, duck xyz and heading (cos, sin), cup xyz, target xy — and the action. A small MLP
(pure torch, L1 like ACT, action chunks of --chunk executed open-loop like the cpu preset's ACT)
is fitted to it, then rolled out closed-loop in `ClawTabletopEnv` on held-out seeds (default
2000.., the seeds of experiments/probe_act_scratch.py) and scored with the env's own progress tracker.

If this policy, which is handed the object poses exactly, cannot reach the issue's target on
held-out layouts with 20 demos, no image policy of the same data can: the layout spread, not the
vision stack, decides. Frames are not rendered (the camera is stubbed), so a row takes a minute or two.

    OMP_NUM_THREADS=2 .venv/bin/python experiments/probe_bc_privileged.py --task push_duck --demos 20 --n 20

`--pretrain_videos N` maps Table 3's headroom the same cheap way (issue 37): N teleop episodes of the
task on seeds disjoint from the demos and the evaluation (`--pretrain_seed`.., their actions used
only by the arms that may see them) pretrain the policy, which is then fine-tuned on the K demos.
One invocation evaluates every arm on the same held-out seeds (paired):

- `scratch`: the K demos only (the row above);
- `oracle_frozen`: pretrained on the videos' true actions, trunk frozen, a fresh head fitted on the
  K demos (the paper's protocol: the encoder frozen, the rest fine-tuned);
- `oracle_whole`: the same pretraining, every weight fine-tuned at `--finetune_lr_scale` times the
  learning rate (whole-policy transfer, possible because the action space matches);
- `proxy_frozen`: pretrained on stand-in latents, a fixed random linear map of each action to
  `--proxy_dim` dims plus Gaussian noise scaled so a linear probe of the action from the latent has
  R^2 = `--proxy_r2` (1: perfect latents in another space; where CLAW's probe sits: docs/log/2026-12-22-probe-folds-act-32px.md),
  then frozen and fine-tuned like `oracle_frozen`;
- `oracle_unfrozen`, `proxy_unfrozen`: the trunk kept under a fresh head and fine-tuned too, at
  `--finetune_lr_scale` times the head's learning rate (the reported variant beside the frozen one;
  the only transfer a latent pretraining allows beyond the frozen trunk, as its head predicts latents).

If `oracle_*` cannot beat `scratch` at a K, no latent can; the gap `proxy_frozen` recovers at a given
R^2 says how good the latents must be.

    OMP_NUM_THREADS=2 .venv/bin/python experiments/probe_bc_privileged.py --task push_duck --layout wide \
        --demos 10 --pretrain_videos 200 --chunk 1 --n 100
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

from claw_sim.env import ClawTabletopEnv
from claw_sim.teleop import run_episode


def scene_obs(env: ClawTabletopEnv) -> np.ndarray:
    duck_rot = env.data.xmat[env._duck_body].reshape(3, 3)
    yaw = math.atan2(duck_rot[1, 0], duck_rot[0, 0])
    return np.r_[env.ee_pos, env.closure, env.duck_pos, math.cos(yaw), math.sin(yaw), env.cup_pos, env.target_pos].astype(np.float32)


def make_env(task: str, layout: str) -> ClawTabletopEnv:
    env = ClawTabletopEnv(task=task, image_size=16, layout=layout)
    env._render_camera = lambda camera: np.zeros((16, 16, 3), np.uint8)  # perception is not the question
    return env


CACHE = Path(os.environ.get("PROBE_BC_CACHE", "/tmp/probe_bc"))


def record(task: str, seeds: range, layout: str) -> tuple[list[np.ndarray], list[np.ndarray], int]:
    """The teleoperator's successful episodes on `seeds` (cached under $PROBE_BC_CACHE: the
    simulator is deterministic per seed, and pretraining sets are hundreds of episodes)."""
    path = CACHE / f"{task}_{layout}_{seeds.start}_{seeds.stop}.npz"
    if path.exists():
        z = np.load(path)
        n = int(z["kept"])
        return [z[f"o{i}"] for i in range(n)], [z[f"a{i}"] for i in range(n)], n
    obs_eps, act_eps, ok = _record(task, seeds, layout)
    CACHE.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, kept=ok, **{f"o{i}": o for i, o in enumerate(obs_eps)}, **{f"a{i}": a for i, a in enumerate(act_eps)})
    os.replace(tmp, path)
    return obs_eps, act_eps, ok


def _record(task: str, seeds: range, layout: str) -> tuple[list[np.ndarray], list[np.ndarray], int]:
    env = make_env(task, layout)
    obs_eps, act_eps, ok = [], [], 0
    for seed in seeds:
        obs, acts = [], []
        res = run_episode(env, seed, on_step=lambda o, a: (obs.append(scene_obs(env)), acts.append(np.asarray(a, np.float32))))  # noqa: B023  (called within this iteration)
        if res["success"]:  # claw-sim-record keeps only successful demos
            ok += 1
            obs_eps.append(np.stack(obs))
            act_eps.append(np.stack(acts))
    return obs_eps, act_eps, ok


def chunks(obs_eps, act_eps, k: int):
    xs, ys = [], []
    for o, a in zip(obs_eps, act_eps):
        pad = np.concatenate([a, np.repeat(a[-1:], k, 0)])  # ACT pads past the episode end as well
        for t in range(len(o)):
            xs.append(o[t])
            ys.append(pad[t : t + k].reshape(-1))
    return torch.tensor(np.stack(xs)), torch.tensor(np.stack(ys))


def make_net(d_in: int, d_out: int, hidden: int, head_layers: int = 1) -> nn.Sequential:
    """A trunk (the first two layers: the "encoder" a fine-tune may freeze) and a head of
    `head_layers` layers (1: the probe's original MLP, layer for layer)."""
    head = [m for _ in range(head_layers - 1) for m in (nn.Linear(hidden, hidden), nn.ReLU())]
    return nn.Sequential(nn.Linear(d_in, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(),  # trunk: [0:4]
                         *head, nn.Linear(hidden, d_out))


def train(x: torch.Tensor, y: torch.Tensor, steps: int, hidden: int, seed: int, batch: int = 64,
          net: nn.Sequential | None = None, norm=None, freeze_trunk: bool = False, lr: float = 1e-3,
          head_layers: int = 1, fresh_head: bool = False, trunk_lr: float | None = None) -> nn.Module:
    """L1 on normalised chunks. `net`: continue from it (`freeze_trunk`: its trunk frozen under a
    fresh head); `norm`: keep the pretraining's (mx, sx) or (mx, sx, my, sy), so the pretrained
    layers see the inputs (and, when the head is kept, produce the outputs) on their own scale."""
    torch.manual_seed(seed)
    norm = tuple(norm or ())
    mx, sx = norm[:2] if norm else (x.mean(0), x.std(0).clamp_min(1e-3))
    my, sy = norm[2:] if len(norm) == 4 else (y.mean(0), y.std(0).clamp_min(1e-3))
    if net is None:
        net = make_net(x.shape[1], y.shape[1], hidden, head_layers)
    if freeze_trunk or fresh_head:
        head = make_net(x.shape[1], y.shape[1], hidden, head_layers)[4:]  # a fresh head, as the paper's fine-tune swaps it
        net = nn.Sequential(*net[:4], *head)
    if freeze_trunk:
        for p in net[:4].parameters():
            p.requires_grad_(False)
    net.train()
    groups = [{"params": [p for p in net[4:].parameters()]}]
    if not freeze_trunk:
        groups.append({"params": list(net[:4].parameters()), "lr": lr if trunk_lr is None else trunk_lr})
    opt = torch.optim.AdamW(groups, lr=lr, weight_decay=1e-4)
    xn, yn = (x - mx) / sx, (y - my) / sy
    for _ in range(steps):
        idx = torch.randint(0, len(xn), (batch,))
        loss = (net(xn[idx]) - yn[idx]).abs().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    net.eval()
    net.norm = (mx, sx, my, sy)
    net.final_loss = float(loss.detach())
    return net


def proxy_latents(y: torch.Tensor, dim: int, r2: float, seed: int) -> torch.Tensor:
    """Stand-in latents: a fixed random linear map of each action chunk to `dim` dims, plus noise
    whose variance makes the best linear read-out of the (standardised) action reach R^2 = `r2`."""
    g = torch.Generator().manual_seed(seed)
    yn = (y - y.mean(0)) / y.std(0).clamp_min(1e-3)
    w = torch.randn(y.shape[1], dim, generator=g) / math.sqrt(y.shape[1])
    z = yn @ w
    if r2 >= 1.0:
        return z
    # Noise sigma^2 per latent dim: with z = yn W + e, the read-out of yn has R^2 = s / (s + sigma^2)
    # along each direction of W's row space where s is its signal variance; matching the mean R^2 of
    # the standardised action to `r2` is solved by bisection on sigma.
    cov = torch.cov(yn.T)
    lo, hi = 0.0, 100.0
    for _ in range(60):
        sig = (lo + hi) / 2
        # linear read-out yn ~ z: R^2_j = 1 - residual_j / var_j, residual = cov - cov W (W^T cov W + s^2 I)^-1 W^T cov
        m = w.T @ cov @ w + sig**2 * torch.eye(dim)
        resid = cov - cov @ w @ torch.linalg.solve(m, w.T @ cov)
        got = float((1 - resid.diagonal() / cov.diagonal()).mean())
        lo, hi = (sig, hi) if got > r2 else (lo, sig)
    return z + sig * torch.randn(z.shape, generator=g)


@torch.no_grad()
def evaluate(net: nn.Module, task: str, seeds: range, k: int, execute: int, layout: str) -> list[float]:
    env = make_env(task, layout)
    mx, sx, my, sy = net.norm
    scores = []
    for seed in seeds:
        env.reset(seed=seed)
        queue: list[np.ndarray] = []
        info = {"score": 0}
        for _ in range(env.spec_task.max_episode_steps):
            if not queue:
                o = torch.tensor(scene_obs(env))[None]
                plan = (net((o - mx) / sx) * sy + my).reshape(k, 4).numpy()
                queue = list(plan[:execute])
            _, _, done, _, info = env.step(queue.pop(0))
            if done:
                break
        scores.append(float(info["score"]))
    return scores


def paired_p(a: list[float], b: list[float]) -> float:
    """Two-sided paired sign-flip permutation test of mean(a - b) (the same evaluation seeds)."""
    from scipy.stats import permutation_test

    d = np.asarray(a) - np.asarray(b)
    if not np.any(d):
        return 1.0
    res = permutation_test((d,), np.mean, permutation_type="samples", n_resamples=20000,
                           alternative="two-sided", random_state=np.random.default_rng(0))
    return float(res.pvalue)


def summary(scores: list[float]) -> dict:
    sem = float(np.std(scores, ddof=1) / math.sqrt(len(scores))) if len(scores) > 1 else float("nan")
    return {"mean": round(float(np.mean(scores)), 3), "sem": round(sem, 3), "n": len(scores)}


def fine_tunes(prefix: str, pre: nn.Module, arms: list[str], x, y, args) -> dict[str, nn.Module]:
    """`<prefix>_frozen` and `<prefix>_unfrozen` from a pretrained net: its trunk under a fresh head,
    frozen or fine-tuned at `--finetune_lr_scale` times the head's learning rate."""
    out = {}
    for variant, kw in (("frozen", {"freeze_trunk": True}),
                        ("unfrozen", {"fresh_head": True, "trunk_lr": 1e-3 * args.finetune_lr_scale})):
        if f"{prefix}_{variant}" in arms:
            out[f"{prefix}_{variant}"] = train(x, y, args.steps, args.hidden, args.seed, head_layers=args.head_layers,
                                               net=copy.deepcopy(pre), norm=pre.norm[:2], **kw)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="push_duck")
    ap.add_argument("--demos", type=int, default=20, help="demo seeds 0..demos-1 (failed demos are dropped)")
    ap.add_argument("--n", type=int, default=20, help="held-out evaluation trials")
    ap.add_argument("--eval_seed", type=int, default=2000)
    ap.add_argument("--chunk", type=int, default=10)
    ap.add_argument("--execute", type=int, default=None, help="actions executed per chunk (default: all)")
    ap.add_argument("--steps", type=int, default=4000, help="training steps on the demos (scratch and every fine-tune)")
    ap.add_argument("--hidden", type=int, default=256)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--layout", default="wide", help="claw_sim.tasks.LAYOUTS: wide | table")
    ap.add_argument("--pretrain_videos", type=int, default=0, help="task episodes to pretrain on (0: the scratch row only)")
    ap.add_argument("--pretrain_seed", type=int, default=50000, help="their first seed (disjoint from demos and evaluation)")
    ap.add_argument("--pretrain_steps", type=int, default=8000)
    ap.add_argument("--finetune_lr_scale", type=float, default=0.1, help="oracle_whole's learning rate, and the *_unfrozen arms' trunk's, times 1e-3")
    ap.add_argument("--proxy_dim", type=int, default=32)
    ap.add_argument("--proxy_r2", type=float, default=0.5)
    ap.add_argument("--arms", default="scratch,oracle_frozen,oracle_whole,proxy_frozen")
    ap.add_argument("--head_layers", type=int, default=2, help="with --pretrain_videos: the layers after the trunk (fine-tuned when it is frozen)")
    args = ap.parse_args()
    execute = args.execute or args.chunk
    held_seeds = range(args.eval_seed, args.eval_seed + args.n)

    t0 = time.time()
    obs_eps, act_eps, ok = record(args.task, range(args.demos), args.layout)
    x, y = chunks(obs_eps, act_eps, args.chunk)
    t1 = time.time()
    if args.pretrain_videos == 0:
        net = train(x, y, args.steps, args.hidden, args.seed)
        t2 = time.time()
        held = evaluate(net, args.task, held_seeds, args.chunk, execute, args.layout)
        own = evaluate(net, args.task, range(min(10, args.demos)), args.chunk, execute, args.layout)
        t3 = time.time()
        sem = float(np.std(held, ddof=1) / math.sqrt(len(held))) if len(held) > 1 else float("nan")
        row = {
            "task": args.task, "layout": args.layout, "demos": args.demos, "kept": ok, "frames": len(x), "chunk": args.chunk, "execute": execute,
            "steps": args.steps, "seed": args.seed, "train_l1": round(net.final_loss, 3),
            "held_out_mean": round(float(np.mean(held)), 3), "held_out_sem": round(sem, 3), "n": len(held),
            "held_out_scores": held, "train_seeds_mean": round(float(np.mean(own)), 3),
            "wall_s": {"record": round(t1 - t0), "train": round(t2 - t1), "eval": round(t3 - t2)},
        }
        print(json.dumps(row))
        return

    pre_seeds = range(args.pretrain_seed, args.pretrain_seed + args.pretrain_videos)
    overlap = set(pre_seeds) & (set(range(args.demos)) | set(held_seeds))
    if overlap:
        raise SystemExit(f"--pretrain_seed: pretraining seeds overlap the demos or the evaluation: {sorted(overlap)[:5]}...")
    pre_obs, pre_act, pre_ok = record(args.task, pre_seeds, args.layout)
    px, py = chunks(pre_obs, pre_act, args.chunk)
    t2 = time.time()
    arms = args.arms.split(",")
    nets: dict[str, nn.Module] = {}
    if "scratch" in arms:
        nets["scratch"] = train(x, y, args.steps, args.hidden, args.seed, head_layers=args.head_layers)
    if {"oracle_frozen", "oracle_whole", "oracle_unfrozen"} & set(arms):
        pre = train(px, py, args.pretrain_steps, args.hidden, args.seed, head_layers=args.head_layers)
        nets.update(fine_tunes("oracle", pre, arms, x, y, args))
        if "oracle_whole" in arms:
            nets["oracle_whole"] = train(x, y, args.steps, args.hidden, args.seed, head_layers=args.head_layers, net=copy.deepcopy(pre), norm=pre.norm,
                                         lr=1e-3 * args.finetune_lr_scale)
    if {"proxy_frozen", "proxy_unfrozen"} & set(arms):
        pz = proxy_latents(py, args.proxy_dim, args.proxy_r2, args.seed)
        pre_z = train(px, pz, args.pretrain_steps, args.hidden, args.seed, head_layers=args.head_layers)
        nets.update(fine_tunes("proxy", pre_z, arms, x, y, args))
    t3 = time.time()
    scores = {arm: evaluate(net, args.task, held_seeds, args.chunk, execute, args.layout) for arm, net in nets.items()}
    t4 = time.time()
    row = {
        "task": args.task, "layout": args.layout, "demos": args.demos, "kept": ok, "pretrain_videos": args.pretrain_videos,
        "pretrain_kept": pre_ok, "chunk": args.chunk, "execute": execute, "steps": args.steps, "pretrain_steps": args.pretrain_steps,
        "seed": args.seed, "proxy_r2": args.proxy_r2, "eval_seeds": [held_seeds.start, held_seeds.stop - 1],
        "arms": {arm: summary(s) for arm, s in scores.items()},
        "p_vs_scratch": {arm: round(paired_p(s, scores["scratch"]), 4) for arm, s in scores.items() if arm != "scratch" and "scratch" in scores},
        "scores": scores,
        "wall_s": {"record": round(t2 - t0), "train": round(t3 - t2), "eval": round(t4 - t3)},
    }
    print(json.dumps(row))


if __name__ == "__main__":
    main()
