"""`claw-viz`: Rerun recordings of CLAW datasets, world-model imagination and policy rollouts.

Writes a `.rrd` file (no viewer, no network port) unless `--spawn=true` opens the viewer. Views:
`episode`, `imagination`, `transfer`, `retrieval`, `policy`, or `all` (one recording, one tab each);
`plan` (not in `all`) shows a saved `claw-plan` problem (`--plan_file=<output_dir>/viz_problem.npz`).

Examples:

```bash
# 1. an episode of a relabelled dataset with its latent actions as time series
claw-viz --view=episode --dataset.repo_id=local/play_latent --dataset.root=DIR --episode=3
# 2. imagination: ground truth vs rollout with the inferred latents, per-step PSNR
claw-viz --view=imagination --dataset.repo_id=local/play --dataset.root=DIR --claw_path=CKPT --horizon=8
# 3. transfer: episode 0's latents applied to episode 25's first frame (paper Fig. 3)
claw-viz --view=transfer --dataset.repo_id=local/play --dataset.root=DIR --claw_path=CKPT --episode=0 --target_episode=25
# 4. retrieval: 3 query transitions and their 5 nearest latents (paper Fig. 2)
claw-viz --view=retrieval --dataset.repo_id=local/play_latent --dataset.root=DIR --top_k=5 --num_queries=3
# 5. a policy rollout in the claw_ur5 simulator with its predicted actions
claw-viz --view=policy --policy_path=outputs/claw-demo/train/claw_act_push_duck/checkpoints/last/pretrained_model --task=push_duck
#    (--layout=table: the layouts claw-demo's demos and evaluations use; default wide)
# 6. a claw-plan problem: chosen plans, CEM candidates, imagined vs real frames
claw-viz --view=plan --plan_file=outputs/plan/ninja/viz_problem.npz
```
Open a recording with `rerun FILE.rrd`.
"""

import logging
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from lerobot.configs import parser

VIEWS = ("episode", "imagination", "transfer", "retrieval", "policy", "plan")
ALL_VIEWS = VIEWS[:5]  # `--view=all`; `plan` reads a claw-plan output instead of a dataset


@dataclass
class VizDatasetConfig:
    repo_id: str | None = None
    root: Path | None = None


@dataclass
class VizConfig:
    # episode | imagination | transfer | retrieval | policy | all, or a comma-separated list.
    view: str = "episode"
    dataset: VizDatasetConfig = field(default_factory=VizDatasetConfig)
    # `claw` checkpoint (folder or Hub id): needed by imagination and transfer, and by episode /
    # retrieval when the dataset has no latent `action` column.
    claw_path: str | None = None
    # Policy checkpoint for the policy view (e.g. a fine-tuned claw_act) and the simulator task.
    policy_path: str | None = None
    task: str = "push_duck"
    # Policy view: the family of initial layouts of the simulator (wide | table; claw_sim.tasks.LAYOUTS).
    layout: str = "wide"
    # Episode shown by episode / imagination, the source episode of transfer, the first retrieval query.
    episode: int = 0
    # Transfer: the episode whose first frame receives the source latents.
    target_episode: int = 1
    # First frame (within the episode) of imagination / transfer / the first retrieval query.
    start_frame: int = 0
    # Transitions rolled out by imagination / transfer.
    horizon: int = 8
    # Sampler steps of the world model (null = the checkpoint's num_sampling_steps).
    num_sampling_steps: int | None = None
    # Retrieval: neighbours per query, number of queries, cap on database transitions.
    top_k: int = 5
    num_queries: int = 3
    max_database_frames: int = 5000
    exclude_same_episode: bool = True
    # Policy view: cap on env steps (null = the env's episode length).
    max_steps: int | None = None
    seed: int = 0
    device: str = "cpu"
    # Plan view: the viz_problem.npz claw-plan wrote into its --output_dir.
    plan_file: Path | None = None
    # Output .rrd file (default outputs/claw-viz/<view>.rrd).
    output: Path | None = None
    # Open the Rerun viewer as well as writing the file.
    spawn: bool = False

    def views(self) -> list[str]:
        names = list(ALL_VIEWS) if self.view == "all" else [v.strip() for v in self.view.split(",") if v.strip()]
        bad = [v for v in names if v not in VIEWS]
        if bad or not names:
            raise ValueError(f"--view={self.view!r}: unknown view(s) {bad}; choose from {list(VIEWS)} or 'all'")
        return names


def _queries(cfg: VizConfig, data, stride: int) -> list[tuple[int, int]]:
    """The first query is --episode/--start_frame; the others are drawn with --seed across episodes."""
    queries = [(cfg.episode, cfg.start_frame)]
    rng = np.random.default_rng(cfg.seed)
    candidates = [(ep, f) for ep, (a, b) in enumerate(data.ranges) for f in range(0, b - a - stride)]
    rng.shuffle(candidates)
    for cand in candidates:
        if len(queries) >= cfg.num_queries:
            break
        if cand[0] not in {q[0] for q in queries}:
            queries.append(cand)
    return queries


def write_views(cfg: VizConfig) -> Path:
    """Logs the requested views into one recording and returns the .rrd path."""
    import rerun as rr
    import rerun.blueprint as rrb

    from claw_pipeline.common.views import DatasetView, load_claw
    from claw_pipeline.viz.world_model import log_episode, log_imagination, log_retrieval, log_transfer

    views = cfg.views()
    out = Path(cfg.output) if cfg.output else Path("outputs/claw-viz") / f"{cfg.view.replace(',', '_')}.rrd"
    needs_data = [v for v in views if v not in ("policy", "plan")]
    if needs_data and (cfg.dataset.repo_id is None or cfg.dataset.root is None):
        raise ValueError(f"view(s) {needs_data} need --dataset.repo_id and --dataset.root")
    needs_claw = [v for v in views if v in ("imagination", "transfer")]
    if needs_claw and cfg.claw_path is None:
        raise ValueError(f"view(s) {needs_claw} need a claw checkpoint: --claw_path=.../pretrained_model")
    if "policy" in views and cfg.policy_path is None:
        raise ValueError("the policy view needs --policy_path=<claw_act or act checkpoint> (and --task)")
    if "plan" in views and cfg.plan_file is None:
        raise ValueError("the plan view needs --plan_file=<claw-plan output_dir>/viz_problem.npz")

    policy = load_claw(cfg.claw_path, cfg.device) if cfg.claw_path else None
    data = None
    if needs_data:
        data = DatasetView(cfg.dataset.repo_id, cfg.dataset.root,
                           camera_key=getattr(policy, "image_key", None) if policy is not None else None)

    out.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream("claw_viz", recording_id=f"claw_viz_{'_'.join(views)}")
    if cfg.spawn:
        rec.spawn()
    tmp = out.with_suffix(".rrd.partial")  # renamed at the end: a half-written file never looks done
    rec.save(tmp)
    tabs = []
    for view in views:
        logging.info("claw-viz: logging the %s view", view)
        if view == "episode":
            tabs.append(log_episode(rec, data, cfg.episode, policy, cfg.device))
        elif view == "imagination":
            res = log_imagination(rec, data, policy, cfg.episode, cfg.start_frame, cfg.horizon, cfg.device,
                                  cfg.num_sampling_steps, cfg.seed)
            print(f"[claw-viz] imagination PSNR per step (dB): {[round(p, 2) for p in res['psnr']]}", flush=True)
            tabs.append(res["view"])
        elif view == "transfer":
            tabs.append(log_transfer(rec, data, policy, cfg.episode, cfg.target_episode, cfg.start_frame,
                                     cfg.horizon, cfg.device, cfg.num_sampling_steps, cfg.seed))
        elif view == "retrieval":
            stride = _database_stride(data, policy)
            res = log_retrieval(rec, data, policy, stride, _queries(cfg, data, stride), cfg.top_k, cfg.device,
                                cfg.max_database_frames, cfg.exclude_same_episode)
            tabs.append(res["view"])
        elif view == "policy":
            from claw_pipeline.viz.policy import log_policy, run_policy_episode

            episode = run_policy_episode(cfg.policy_path, cfg.task, cfg.device, cfg.seed, cfg.max_steps,
                                         layout=cfg.layout)
            tabs.append(log_policy(rec, episode, cfg.task, cfg.policy_path))
        elif view == "plan":
            from claw_pipeline.common.plan_view import log_plan

            tabs.append(log_plan(rec, cfg.plan_file))
    rec.send_blueprint(rrb.Blueprint(rrb.Tabs(*tabs) if len(tabs) > 1 else tabs[0], collapse_panels=False))
    rec.flush()
    rec.disconnect()
    tmp.replace(out)
    print(f"[claw-viz] wrote {out} (views: {', '.join(views)}); open it with: rerun {out}", flush=True)
    return out


def _database_stride(data, policy) -> int:
    """Stride of the latents: claw-relabel's record (meta/claw_relabel.json), else the checkpoint's, else 1."""
    from claw_pipeline.common.views import claw_stride, relabel_info

    info = relabel_info(data.root)
    if info and isinstance(info.get("frame_stride"), int):
        return info["frame_stride"]
    return claw_stride(policy) if policy is not None else 1


@parser.wrap()
def _main(cfg: VizConfig) -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    try:
        write_views(cfg)
    except (ValueError, FileNotFoundError) as exc:
        raise SystemExit(f"claw-viz: {exc}") from None


def main() -> None:
    """Console script `claw-viz`; a bare `--spawn` means `--spawn=true`."""
    from claw_pipeline.common.stages import expand_bare_flags

    sys.argv = [sys.argv[0], *expand_bare_flags(sys.argv[1:], ("spawn", "exclude_same_episode"))]
    _main()


if __name__ == "__main__":
    main()
