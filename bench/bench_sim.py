"""Speed of the simulated tabletop on one CPU core, and the scripted teleoperator's success rates.

    MUJOCO_GL=egl .venv/bin/python bench/bench_sim.py                 # speed + 20 teleop seeds per task
    MUJOCO_GL=egl .venv/bin/python bench/bench_sim.py --teleop_seeds=0 --steps=100

Pins itself to one core and sets LP_NUM_THREADS=1 (llvmpipe's render threads) before MuJoCo loads,
so the figures are per core. Every figure comes from this one run; ratios compare within it.
"""

import argparse
import json
import os
import sys
import time

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ["LP_NUM_THREADS"] = "1"
if hasattr(os, "sched_setaffinity"):
    os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from claw_sim.env import ClawTabletopEnv  # noqa: E402
from claw_sim.tasks import TASKS  # noqa: E402
from claw_sim.teleop import run_episode  # noqa: E402


def steps_per_second(env: ClawTabletopEnv, steps: int, seed: int = 0) -> tuple[float, float]:
    """(steps per wall-clock second, steps per CPU second of this process). On a shared machine the
    second is the one to trust: other tenants' load stretches wall time, not CPU time."""
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, (steps, 4)).astype(np.float32)
    wall, cpu = time.perf_counter(), time.process_time()
    for a in actions:
        env.step(a)
    return steps / (time.perf_counter() - wall), steps / (time.process_time() - cpu)


def breakdown(env: ClawTabletopEnv, steps: int) -> dict[str, float]:
    """Physics (+IK) alone and one 64-px render alone, per CPU second."""
    env.reset(seed=0)
    actions = np.random.default_rng(1).uniform(-1, 1, (steps, 4))
    start = time.process_time()
    for a in actions:
        env._apply_action(a)
        mujoco.mj_step(env.model, env.data, nstep=env._n_substeps)
    physics = steps / (time.process_time() - start)
    start = time.process_time()
    for _ in range(steps):
        env._render_camera("front")
    render = steps / (time.process_time() - start)
    return {"physics_steps_per_cpu_s": physics, "renders_per_cpu_s": render}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=200, help="env steps per speed figure")
    ap.add_argument("--reference_steps", type=int, default=15, help="steps with MuJoCo's default visuals (slow)")
    ap.add_argument("--teleop_seeds", type=int, default=20, help="seeds per task and embodiment (0: skip)")
    ap.add_argument("--out", default=None, help="also write the figures as JSON here")
    args = ap.parse_args()
    results: dict = {"cpu_affinity": sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None}

    print(f"one core, LP_NUM_THREADS=1, 64x64 pixels, {args.steps} random-action steps per figure")
    for embodiment in ("ur5e", "hand"):
        env = ClawTabletopEnv("push_and_cover_duck", embodiment=embodiment)
        results[f"{embodiment}_steps_per_s"] = steps_per_second(env, args.steps)
        results[f"{embodiment}_breakdown"] = breakdown(env, args.steps)
        env.close()
    env = ClawTabletopEnv("push_and_cover_duck", fast_visuals=False)
    results["ur5e_default_visuals_steps_per_s"] = steps_per_second(env, args.reference_steps)
    env.close()
    env = ClawTabletopEnv("push_and_cover_duck", image_size=256)
    results["ur5e_256px_steps_per_s"] = steps_per_second(env, max(args.steps // 4, 10))
    env.close()

    def line(label: str, key: str, note: str = "") -> None:
        wall, cpu = results[key]
        print(f"  {label:30s}: {wall:7.1f} steps/s wall, {cpu:7.1f} steps per CPU-s{note}")

    line("UR5e, fast visuals", "ur5e_steps_per_s", "   (target >= 50)")
    line("UR5e, MuJoCo default visuals", "ur5e_default_visuals_steps_per_s")
    line("UR5e, fast visuals, 256 px", "ur5e_256px_steps_per_s")
    line("hand, fast visuals", "hand_steps_per_s")
    ratio = results["ur5e_steps_per_s"][1] / results["ur5e_default_visuals_steps_per_s"][1]
    print(f"  fast / default visuals (CPU time): {ratio:.1f}x")
    for embodiment in ("ur5e", "hand"):
        b = results[f"{embodiment}_breakdown"]
        print(f"  {embodiment} per CPU-s: physics+IK {b['physics_steps_per_cpu_s']:.0f} steps, "
              f"64-px render {b['renders_per_cpu_s']:.0f} frames")
    print(f"  load average during the run: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")

    if args.teleop_seeds > 0:
        print(f"scripted teleoperator, seeds 0..{args.teleop_seeds - 1}:")
        results["teleop"] = {}
        for embodiment in ("ur5e", "hand"):
            for task in TASKS:
                env = ClawTabletopEnv(task, embodiment=embodiment)
                runs = [run_episode(env, seed) for seed in range(args.teleop_seeds)]
                env.close()
                ok = sum(r["success"] for r in runs)
                mean_score = float(np.mean([r["score"] for r in runs]))
                mean_steps = float(np.mean([r["steps"] for r in runs if r["success"]] or [0]))
                failed = [r["seed"] for r in runs if not r["success"]]
                results["teleop"][f"{embodiment}/{task}"] = {
                    "success": ok, "seeds": len(runs), "mean_score": mean_score, "mean_steps": mean_steps, "failed_seeds": failed
                }
                print(f"  {embodiment:5s} {task:20s} {ok:3d}/{len(runs)} = {100 * ok / len(runs):5.1f}%  "
                      f"mean score {mean_score:.2f}  mean demo length {mean_steps:.0f} steps  failed seeds {failed}")
    if args.out:
        with open(args.out, "w") as f:
            json.dump(results, f, indent=1)


if __name__ == "__main__":
    sys.exit(main())
