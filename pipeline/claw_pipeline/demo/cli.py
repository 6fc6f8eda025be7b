"""`claw-demo`: the paper's story end to end, on a simulated UR5, through the project's public commands.

play video (robot arm + a second "hand" embodiment, no actions) → merge → train `claw` →
`claw-diagnose` (and its action probe on held-out UR5e play recorded with its actions) → `claw-relabel` (latent actions) → pretrain `claw_act` on the latents → 20 teleop
demos per task → fine-tune `claw_act` and train the scratch baseline per task → `lerobot-eval` both
on Push / Cover / Push-Cover → `claw-viz` recording → report (Table 3 layout, diagnostics, timings).
Beside it the *oracle* row: `claw_act` pretrained on the same play's true actions, then fine-tuned
and evaluated like `claw_act`. With the oracle, play is recorded once with its actions
(`observation.state` removed, `lerobot-edit-dataset --operation.type=remove_feature`, then merged),
and CLAW trains on a copy with the action removed too: the same frames by construction.
Play is recorded on the `wide` layouts; the demos and every evaluation on the preset's `layout`.

Examples:

```bash
claw-demo                                   # CPU default into outputs/claw-demo (≈ 25-30 min on 2 cores)
claw-demo --quick --output_dir=/tmp/smoke   # every stage with tiny sizes (CI smoke test, ≤ 3 min)
claw-demo --preset=gpu --device=cuda        # paper-sized CLAW, ImageNet ResNet-18 in ACT
claw-demo --redo=[train_claw]               # force one stage (and nothing else) to run again
claw-demo --dry_run                         # print the stage commands without running them
```

Rerunning with the same `--output_dir` resumes: finished stages are skipped, an interrupted stage is
cleaned up and redone. Sizes of a finished run are not rechecked — use a new folder for a new preset.
"""


import logging
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from lerobot.configs import parser

from claw_pipeline.common.reports import provenance
from claw_pipeline.common.stages import StageFailed, StageRunner, expand_bare_flags
from claw_pipeline.demo.pipeline import Pipeline
from claw_pipeline.demo.presets import TASKS, Preset, get_preset
from claw_pipeline.demo.report import build_report, render_markdown, write_report


@dataclass
class DemoConfig:
    # Where everything goes (datasets/, train/, eval/, viz/, logs/, report.md, report.json).
    output_dir: Path = Path("outputs/claw-demo")
    # Size preset: cpu (default, ≈ 25-30 min on 2 cores) | quick (CI smoke test) | gpu.
    preset: str = "cpu"
    # Shorthand for --preset=quick.
    quick: bool = False
    # Torch device for training and evaluation; default: the preset's (cpu, or cuda for gpu).
    device: str | None = None
    # Tasks to fine-tune and evaluate on (default: the paper's three).
    tasks: list[str] = field(default_factory=lambda: list(TASKS))
    # Use torchvision's ImageNet ResNet-18 in ACT (needs the weights download or a cached file in
    # $TORCH_HOME/hub/checkpoints); default: on for the gpu preset, off otherwise.
    imagenet_backbone: bool | None = None
    # Overrides of the preset's sizes (null = the preset's value).
    play_episodes: int | None = None
    probe_play_episodes: int | None = None  # held-out play with actions for the action probe (0 = none)
    demo_episodes: int | None = None
    eval_episodes: int | None = None
    claw_steps: int | None = None
    claw_num_workers: int | None = None  # DataLoader workers of the CLAW stage (cpu preset: 1)
    pretrain_steps: int | None = None
    finetune_steps: int | None = None
    scratch_steps: int | None = None
    # Layout family of the demos, the evaluations and claw-viz's policy rollout (wide | table; null = the
    # preset's, table). Play is always recorded on wide.
    layout: str | None = None
    # The oracle row (claw_act pretrained on the play's true actions); false drops its stages.
    oracle: bool = True
    # Stages run at once when their inputs are ready (null = the preset's: 2 for cpu/quick, 1 for gpu).
    jobs: int | None = None
    # Seed of every lerobot-train run.
    seed: int = 1000
    # Stage names to run again even if they finished.
    redo: list[str] = field(default_factory=list)
    # Write the Rerun recording of the run.
    viz: bool = True
    # Show the children's full output instead of their progress lines (everything is in logs/).
    verbose: bool = False
    # Print the stage list and commands, run nothing.
    dry_run: bool = False

    def resolved_preset(self) -> Preset:
        preset = get_preset("quick" if self.quick else self.preset)
        preset = preset.with_overrides(
            play_episodes=self.play_episodes, probe_play_episodes=self.probe_play_episodes, demo_episodes=self.demo_episodes, eval_episodes=self.eval_episodes,
            claw_steps=self.claw_steps, claw_num_workers=self.claw_num_workers,
            pretrain_steps=self.pretrain_steps, finetune_steps=self.finetune_steps,
            scratch_steps=self.scratch_steps, device=self.device, layout=self.layout,
        )
        from claw_sim.tasks import LAYOUTS

        if preset.layout not in LAYOUTS:
            raise ValueError(f"--layout={preset.layout!r}: choose one of {list(LAYOUTS)}")
        bad = [t for t in self.tasks if t not in TASKS]
        if bad or not self.tasks:
            raise ValueError(f"--tasks={self.tasks} must be a non-empty subset of {list(TASKS)}")
        if preset.probe_play_episodes == 1 or preset.probe_play_episodes < 0:
            raise ValueError(
                f"--probe_play_episodes={preset.probe_play_episodes}: the action probe holds out whole episodes, "
                "so it needs at least 2 (or 0 for no probe)"
            )
        return preset


def run_demo(cfg: DemoConfig) -> dict:
    """Runs (or resumes) the pipeline and writes the report; returns the report dict."""
    start = time.perf_counter()
    pipe = Pipeline(cfg)
    stages = pipe.stages()
    if cfg.dry_run:
        for i, st in enumerate(stages, 1):
            print(f"[{i}/{len(stages)}] {st.name}: {st.title}\n    $ {' '.join(st.command or [])}")
        return {}
    pipe.root.mkdir(parents=True, exist_ok=True)
    (pipe.root / "datasets").mkdir(exist_ok=True)
    (pipe.root / "diagnostics").mkdir(exist_ok=True)
    (pipe.root / "viz").mkdir(exist_ok=True)
    print(f"claw-demo: preset {pipe.p.name}, {len(stages)} stages, output {pipe.root}, "
          f"{cfg.jobs if cfg.jobs is not None else pipe.p.jobs} at a time", flush=True)
    jobs = cfg.jobs if cfg.jobs is not None else pipe.p.jobs
    if pipe.p.device == "cpu":
        # Children share the cores: more OpenMP threads than cores/jobs makes them spin-wait on each
        # other (a tiny lerobot-train step went from ~0.2 s to ~2 s with two children on 2 cores).
        os.environ.setdefault("OMP_NUM_THREADS", str(max(1, (os.cpu_count() or 1) // jobs)))
    results = StageRunner(pipe.root, verbose=cfg.verbose, redo=set(cfg.redo), jobs=jobs).run_all(stages)
    report = build_report(
        preset=pipe.p.name,
        tasks=list(cfg.tasks),
        eval_infos={row: {t: d / "eval_info.json" for t, d in per.items()} for row, per in pipe.evals.items()},
        diagnostics_path=pipe.diagnostics,
        probe_path=pipe.probe_diagnostics if pipe.p.probe_play_episodes else None,
        layout=pipe.p.layout,
        stages=[{"name": r.name, "title": r.title, "status": r.status, "wall_s": r.wall_s} for r in results],
        paths=pipe.paths(),
        total_wall_s=time.perf_counter() - start,
    )
    report["provenance"] = provenance()
    js, md = write_report(report, pipe.root)
    print("\n" + render_markdown(report))
    print(f"report: {md}\n        {js}", flush=True)
    return report


@parser.wrap()
def _main(cfg: DemoConfig) -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    try:
        run_demo(cfg)
    except StageFailed as exc:
        raise SystemExit(f"claw-demo: stage failed\n{exc}\nFix the cause and rerun the same command to resume.") from None
    except ValueError as exc:
        raise SystemExit(f"claw-demo: {exc}") from None


def main() -> None:
    """Console script `claw-demo`; bare boolean flags (`--quick`) are accepted as `--quick=true`."""
    sys.argv = [sys.argv[0], *expand_bare_flags(sys.argv[1:], ("quick", "dry_run", "verbose", "viz", "oracle"))]
    _main()


if __name__ == "__main__":
    main()
