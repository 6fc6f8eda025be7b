"""claw-record-env's recorders: frames per second (wall and per CPU-second of this process), the Crafter
expert's wood rate, and OGBench's render settings against its default look. No dataset is written.

    MUJOCO_GL=egl .venv/bin/python bench/bench_record_env.py --crafter_episodes=30 --ogbench_steps=60

Crafter seeds start at 1000 (apart from the test seeds), Procgen and OGBench at 0.
"""

import argparse
import json
import time

import numpy as np

from claw_sim.benchmarks import make_recorder


def timed(recorder, seeds, max_steps, keep=False):
    frames, results = [], []
    wall, cpu = time.perf_counter(), time.process_time()
    for seed in seeds:
        ep = []
        results.append(recorder.episode(seed, max_steps, lambda image, action: ep.append(image.copy() if keep else None)))  # noqa: B023  (called within this iteration)
        frames.append(ep)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    n = sum(len(f) for f in frames)
    return {"frames": n, "fps_wall": round(n / wall, 1), "fps_cpu": round(n / cpu, 1)}, results, frames


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--crafter_episodes", type=int, default=30)
    ap.add_argument("--crafter_steps", type=int, default=500)
    ap.add_argument("--procgen_episodes", type=int, default=5)
    ap.add_argument("--ogbench_steps", type=int, default=60)
    ap.add_argument("--ogbench_episodes", type=int, default=2)
    args = ap.parse_args()
    out = {}

    for task in ("greedy_wood", "single_wood"):
        rec = make_recorder("crafter", task=task)
        speed, results, _ = timed(rec, range(1000, 1000 + args.crafter_episodes), args.crafter_steps)
        wood = np.array([r["wood"] for r in results])
        out[f"crafter_{task}"] = {
            **speed,
            "episodes": len(results),
            "success_pct": round(100 * float(np.mean(wood > 0)), 1),
            "mean_wood": round(float(wood.mean()), 2),
            "mean_steps": round(float(np.mean([r["steps"] for r in results])), 1),
            "died_pct": round(100 * float(np.mean([r["died"] for r in results])), 1),
            "mean_first_wood_step": round(float(np.mean([r["first_wood_step"] for r in results if r["first_wood_step"]])), 1),
        }
        print(task, out[f"crafter_{task}"], flush=True)

    for game in ("climber", "jumper", "ninja"):
        rec = make_recorder(f"procgen_{game}")
        speed, results, _ = timed(rec, range(args.procgen_episodes), 1000)
        out[f"procgen_{game}"] = {**speed, "mean_steps": round(float(np.mean([r["steps"] for r in results])), 1),
                                  "done_pct": round(100 * float(np.mean([r["done"] for r in results])), 1)}
        print(game, out[f"procgen_{game}"], flush=True)

    base = None
    for render in ("default", "fast", "flat"):
        rec = make_recorder("ogbench_scene", render=render)
        speed, results, frames = timed(rec, range(args.ogbench_episodes), args.ogbench_steps, keep=True)
        rec.close()
        stack = np.concatenate([np.stack(f) for f in frames]).astype(np.float64)
        base = stack if base is None else base
        diff = float(np.abs(stack - base).mean()) if stack.shape == base.shape else None
        out[f"ogbench_{render}"] = {**speed, "mean_abs_diff_vs_default": diff,
                                    "tasks": [r["task"] for r in results], "success": [r["success"] for r in results]}
        print(render, out[f"ogbench_{render}"], flush=True)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
