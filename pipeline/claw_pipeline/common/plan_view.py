"""View 6 (`claw-viz --view=plan --plan_file=<output_dir>/viz_problem.npz`): one `claw-plan` problem.

`claw-plan` saves, for its `--viz_problem`, `viz_problem.npz` (arrays below) and writes `plan.rrd`
with `log_plan`. Per MPC iteration i (timeline `mpc_iteration`): the chosen plan's imagined rollout
(`plan/chosen/h<j>`, the lowest-cost candidate of that decision), the final imagined frame of the
`top_k` best candidates of each CEM iteration (`plan/candidates/cem<j>/rank<r>`), the imagined cost
and the real frame's MSE to the goal; the real frames the executed actions produced are on the
`env_step` timeline (`plan/real`), the start and the goal are static.

npz keys: `start`, `goal` (H, W, 3) uint8; `cand_frames` (I, J, K, H, S, S, 3) uint8 (I MPC
iterations, J CEM iterations, K candidates, horizon H), `cand_costs` (I, J, K), `cand_latents`
(I, J, K, H, d); `chosen` (I, 2) the (CEM iteration, rank) of each chosen plan; `real` (I, E, H, W, 3)
uint8 (E env steps per iteration); `real_mse` (I,); `success` (), `seed` ().
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from claw_pipeline.common.views import to_uint8_hwc

NPZ, RRD = "viz_problem.npz", "plan.rrd"


def viz_arrays(problem, calls: list[dict], iterations: list[dict], cem_iterations: int, record: dict) -> dict:
    """What save_viz writes, from planning.CandidateRecorder.calls and run_plan's per-iteration records."""
    n = len(iterations)
    if len(calls) != n * cem_iterations:
        raise RuntimeError(f"recorded {len(calls)} CEM rollout batches for {n} MPC iterations x {cem_iterations}")
    frames = torch.stack([torch.stack([c["frames"] for c in calls[i * cem_iterations:(i + 1) * cem_iterations]])
                          for i in range(n)])  # (I, J, K, H, 3, S, S)
    costs = torch.stack([torch.stack([c["costs"] for c in calls[i * cem_iterations:(i + 1) * cem_iterations]])
                         for i in range(n)])
    latents = torch.stack([torch.stack([c["latents"] for c in calls[i * cem_iterations:(i + 1) * cem_iterations]])
                           for i in range(n)])
    flat = costs.reshape(n, -1).argmin(dim=1)
    chosen = np.stack([(flat // costs.shape[2]).numpy(), (flat % costs.shape[2]).numpy()], axis=1)
    width = max(len(it["real"]) for it in iterations)
    real = np.zeros((n, width, *problem.start.shape), np.uint8)
    for i, it in enumerate(iterations):
        for e, f in enumerate(it["real"]):
            real[i, e] = f
    return {
        "start": problem.start, "goal": problem.goal, "cand_frames": to_uint8_hwc(frames),
        "cand_costs": costs.numpy(), "cand_latents": latents.numpy(), "chosen": chosen.astype(np.int64),
        "real": real, "real_mse": np.asarray(record["claw"]["mse_per_iteration"], np.float64),
        "success": np.asarray(bool(record["claw"]["success"])), "seed": np.asarray(problem.seed),
    }


def save_viz(out: Path, problem, calls, iterations, cem_iterations: int, size: int, record: dict) -> list[Path]:
    """Writes `viz_problem.npz` and, when rerun is installed, `plan.rrd` (both via tmp + rename)."""
    arrays = viz_arrays(problem, calls, iterations, cem_iterations, record)
    tmp = out / (NPZ + ".tmp.npz")
    np.savez_compressed(tmp, **arrays)
    tmp.replace(out / NPZ)
    written = [out / NPZ]
    try:
        import rerun  # noqa: F401
    except ImportError:
        return written
    written.append(write_rrd(out / NPZ, out / RRD))
    return written


def write_rrd(npz_path: Path, rrd_path: Path) -> Path:
    import rerun as rr
    import rerun.blueprint as rrb

    rec = rr.RecordingStream("claw_viz", recording_id="claw_plan")
    tmp = rrd_path.with_suffix(".rrd.partial")
    rec.save(tmp)
    rec.send_blueprint(rrb.Blueprint(log_plan(rec, npz_path), collapse_panels=False))
    rec.flush()
    rec.disconnect()
    tmp.replace(rrd_path)
    return rrd_path


def log_plan(rec, npz_path: str | Path, root: str = "plan"):
    """Logs a saved problem (module docstring) and returns its blueprint tab."""
    import rerun as rr
    import rerun.blueprint as rrb

    npz_path = Path(npz_path)
    if not npz_path.is_file():
        raise FileNotFoundError(f"--plan_file={npz_path} does not exist; claw-plan writes it into its --output_dir")
    d = np.load(npz_path)
    frames, costs, chosen = d["cand_frames"], d["cand_costs"], d["chosen"]
    n, cem, top_k, horizon = frames.shape[:4]
    rec.log(f"{root}/start", rr.Image(d["start"]), static=True)
    rec.log(f"{root}/goal", rr.Image(d["goal"]), static=True)
    rec.log(f"{root}/info", rr.TextDocument(
        f"claw-plan problem, seed {int(d['seed'])}: {n} MPC iterations, success {bool(d['success'])}\n"
        f"chosen = the lowest imagined cost of each decision; candidates = the {top_k} best of each of "
        f"{cem} CEM iterations (final imagined frame)"), static=True)
    step = 0
    for i in range(n):
        rec.reset_time()  # the candidates sit on mpc_iteration only (not on the last env_step as well)
        rec.set_time("mpc_iteration", sequence=i)
        j, r = chosen[i]
        for h in range(horizon):
            rec.log(f"{root}/chosen/h{h}", rr.Image(frames[i, j, r, h]))
        for jj in range(cem):
            for rr_ in range(top_k):
                rec.log(f"{root}/candidates/cem{jj}/rank{rr_}", rr.Image(frames[i, jj, rr_, -1]))
        rec.log(f"{root}/cost/imagined", rr.Scalars(float(costs[i, j, r])))
        rec.log(f"{root}/cost/real", rr.Scalars(float(d["real_mse"][i])))
        for frame in d["real"][i]:
            if frame.any():
                rec.set_time("env_step", sequence=step)
                rec.log(f"{root}/real", rr.Image(frame))
                step += 1
    return rrb.Horizontal(
        rrb.Vertical(rrb.Spatial2DView(origin=f"/{root}/start", name="start"),
                     rrb.Spatial2DView(origin=f"/{root}/goal", name="goal"),
                     rrb.Spatial2DView(origin=f"/{root}/real", name="real"),
                     rrb.TextDocumentView(origin=f"/{root}/info", name="info")),
        rrb.Grid(*[rrb.Spatial2DView(origin=f"/{root}/chosen/h{h}", name=f"chosen h{h}") for h in range(horizon)],
                 name="chosen plan, imagined"),
        rrb.Grid(*[rrb.Spatial2DView(origin=f"/{root}/candidates/cem{j}/rank{r}", name=f"cem{j} #{r}")
                   for j in range(cem) for r in range(top_k)], name="candidates"),
        rrb.TimeSeriesView(origin=f"/{root}/cost", name="cost: imagined vs real"),
        name="6 plan",
    )
