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
"""

from __future__ import annotations

import argparse
import json
import math
import time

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


def record(task: str, seeds: range, layout: str) -> tuple[list[np.ndarray], list[np.ndarray], int]:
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


def train(x: torch.Tensor, y: torch.Tensor, steps: int, hidden: int, seed: int, batch: int = 64) -> nn.Module:
    torch.manual_seed(seed)
    mx, sx = x.mean(0), x.std(0).clamp_min(1e-3)
    my, sy = y.mean(0), y.std(0).clamp_min(1e-3)
    net = nn.Sequential(nn.Linear(x.shape[1], hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, y.shape[1]))
    opt = torch.optim.AdamW(net.parameters(), lr=1e-3, weight_decay=1e-4)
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="push_duck")
    ap.add_argument("--demos", type=int, default=20, help="demo seeds 0..demos-1 (failed demos are dropped)")
    ap.add_argument("--n", type=int, default=20, help="held-out evaluation trials")
    ap.add_argument("--eval_seed", type=int, default=2000)
    ap.add_argument("--chunk", type=int, default=10)
    ap.add_argument("--execute", type=int, default=None, help="actions executed per chunk (default: all)")
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--hidden", type=int, default=256)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--layout", default="wide", help="claw_sim.tasks.LAYOUTS: wide | table")
    args = ap.parse_args()
    execute = args.execute or args.chunk

    t0 = time.time()
    obs_eps, act_eps, ok = record(args.task, range(args.demos), args.layout)
    x, y = chunks(obs_eps, act_eps, args.chunk)
    t1 = time.time()
    net = train(x, y, args.steps, args.hidden, args.seed)
    t2 = time.time()
    held = evaluate(net, args.task, range(args.eval_seed, args.eval_seed + args.n), args.chunk, execute, args.layout)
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


if __name__ == "__main__":
    main()
