"""`claw-paper-eval`: one of the paper's benchmark tables, data → training → evaluation, in one command.

    claw-paper-eval --table=7 --preset=quick --output_dir=/tmp/t7      # every stage, tiny sizes (minutes)
    claw-paper-eval --table=7 --preset=cpu --output_dir=outputs/table7 # ≤ 60 min on 2 cores (estimate)
    claw-paper-eval --table=7 --preset=gpu --output_dir=outputs/table7_gpu
    claw-paper-eval --table=7 --preset=quick --envs=procgen_jumper --output_dir=/tmp/t7j
    claw-paper-eval --table=1 --preset=quick --envs=greedy_wood --output_dir=/tmp/t1  # latent BC + lookup
    claw-paper-eval --table=2 --preset=quick --envs=procgen_jumper --output_dir=/tmp/t2j  # visual planning
    claw-paper-eval --table=3 --preset=quick --envs=push_duck --output_dir=/tmp/t3  # latent-action pretraining

Each table lives in its own package (`TABLES` below: `table7/` for Table 7, `table1/` for Table 1:
latent BC + nearest-neighbour lookup success of Random / LAPO / AdaWorld / CLAW, `table2/` for
Table 2: LAPO / AdaWorld / CLAW / random-plan success rates of claw-plan, `table3/` for Table 3:
ACT pretrained on each LAM's latents of action-free task videos, fine-tuned on K labelled demos,
against Scratch and the true-action Oracle), each with `stages.py`
(the config → a stage list of public commands (claw-record-env, lerobot-train, claw-diagnose, ...)),
`presets.py` (the sizes) and `report.py` (the finished stages → `report.md` / `report.json` in the
paper's layout with the paper's figures beside ours). Every stage runs through the common `StageRunner`: rerun the same command to resume
(finished stages are skipped, an interrupted one is redone).
"""

import importlib
import logging
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from lerobot.configs import parser

from claw_pipeline.common.reports import provenance, write_report_files
from claw_pipeline.common.stages import StageFailed, StageRunner, expand_bare_flags
from claw_pipeline.paper_eval.shared import UsageError, check_run_file, refuse_flags

# The tables claw-paper-eval runs: number → (module, what it measures). A module has `TITLE` and a
# `Pipeline(cfg)` with `root`, `p` (its preset: `name`, `jobs`, `device`), `stages()`, `settings()`
# (pinned in the run file), `report(results, total_wall_s)` and `render(report)`; bad flags raise
# `UsageError` from `Pipeline(cfg)`.
TABLES = {
    7: ("claw_pipeline.paper_eval.table7.stages", "controllability: PSNR and ΔPSNR (Crafter, Procgen Climber / Jumper / Ninja)"),
    1: ("claw_pipeline.paper_eval.table1.stages", "latent BC + nearest-neighbour action lookup (Crafter, OGBench Scene)"),
    2: ("claw_pipeline.paper_eval.table2.stages", "visual planning with MPC-CEM (Crafter, Procgen Jumper / Climber / Ninja)"),
    3: ("claw_pipeline.paper_eval.table3.stages", "latent-action pretraining of ACT on the UR5 tasks (Push, Cover, Push-Cover)"),
}
# Flags only one table has: any other table refuses them rather than ignoring them.
TABLE_ONLY_FLAGS = {3: ("task_videos", "demo_counts", "pretrain_steps", "finetune_steps", "rows")}
NOT_YET = {
}


@dataclass
class PaperEvalConfig:
    # Which paper table (see TABLES): 1, 2, 3 or 7.
    table: int | None = None
    # Size preset: quick (smoke test) | cpu (sized for 2 CPU cores) | gpu (the paper's data sizes).
    preset: str = "cpu"
    # Where everything goes (datasets/, train/, diagnostics/, logs/, report.md, report.json).
    output_dir: Path = Path("outputs/claw-paper-eval")
    # Columns to run (default, empty: all of the table's): `--envs=procgen_jumper` or `--envs=[crafter,procgen_ninja]`.
    envs: list[str] = field(default_factory=list)
    # Overrides of the preset (null = the preset's value).
    train_episodes: int | None = None
    crafter_train_episodes: int | None = None
    eval_episodes: int | None = None
    claw_steps: int | None = None
    batch_size: int | None = None
    seeds: list[int] | None = None
    # Table 7 only: the lerobot-train seeds of the LAPO and AdaWorld rows (`--seeds` is CLAW's and No-Adv's).
    baseline_seeds: list[int] | None = None
    num_samples: int | None = None
    device: str | None = None
    jobs: int | None = None
    # Table 2 only: claw-plan problems per env and row; lookup-set episodes (with actions) per env.
    problems: int | None = None
    lookup_episodes: int | None = None
    # Table 1 only: latent BC training steps (claw_latent_bc) per row, task and seed.
    bc_steps: int | None = None
    # Table 3 only: action-free expert videos per task (ACT's pretraining data), the numbers K of
    # labelled demos per task (the largest is the table's, all are the curve's: `--demo_counts=5,10,20`),
    # ACT's pretraining steps, and the fine-tuning steps (Scratch trains as many).
    task_videos: int | None = None
    demo_counts: list[int] | None = None
    pretrain_steps: int | None = None
    finetune_steps: int | None = None
    # Table 3 only: the rows to run (default, empty: all of them; Scratch is always one), e.g.
    # `--rows=scratch,claw,oracle`. More rows into the same folder add to the run.
    rows: list[str] = field(default_factory=list)
    # Stage names to run again even if they finished.
    redo: list[str] = field(default_factory=list)
    verbose: bool = False
    dry_run: bool = False


def build_pipeline(cfg: PaperEvalConfig):
    """The table's pipeline for this config; a bad --table or flag is a UsageError."""
    if cfg.table is None:
        raise UsageError(f"--table is required: one of {sorted(TABLES)}")
    if cfg.table in NOT_YET and cfg.table not in TABLES:
        raise UsageError(f"--table={cfg.table} ({NOT_YET[cfg.table]}) is not implemented yet; see issues 12 and 13. "
                         f"Implemented: {', '.join(f'--table={t} ({d})' for t, (_, d) in TABLES.items())}")
    if cfg.table not in TABLES:
        raise UsageError(f"--table={cfg.table} is not a table claw-paper-eval runs; choose one of {sorted(TABLES)}")
    for table, names in TABLE_ONLY_FLAGS.items():
        if cfg.table != table:
            refuse_flags(cfg, names, cfg.table, hint=f" (a Table {table} flag)")
    return importlib.import_module(TABLES[cfg.table][0]).Pipeline(cfg)


def run_paper_eval(cfg: PaperEvalConfig) -> dict:
    start = time.perf_counter()
    pipe = build_pipeline(cfg)
    stages = pipe.stages()
    if cfg.dry_run:
        for i, st in enumerate(stages, 1):
            print(f"[{i}/{len(stages)}] {st.name}: {st.title}\n    $ {' '.join(st.command or [])}")
        return {}
    check_run_file(pipe.root, pipe.settings())
    for st in stages:  # datasets/, train/, diagnostics/, ...: the folders the stages write into
        Path(st.output).parent.mkdir(parents=True, exist_ok=True)
    jobs = pipe.p.jobs
    print(f"claw-paper-eval: Table {cfg.table}, preset {pipe.p.name}, envs {pipe.envs}, {len(stages)} stages, "
          f"{jobs} at a time, output {pipe.root}", flush=True)
    if pipe.p.device == "cpu":
        # As claw-demo: more OpenMP threads than cores/jobs make the children spin-wait on each other.
        os.environ.setdefault("OMP_NUM_THREADS", str(max(1, (os.cpu_count() or 1) // jobs)))
    results = StageRunner(pipe.root, verbose=cfg.verbose, redo=set(cfg.redo), jobs=jobs).run_all(stages)
    report = pipe.report(results, time.perf_counter() - start)
    report["provenance"] = provenance()
    js, md = write_report_files(report, pipe.root, pipe.render)
    print("\n" + pipe.render(report))
    print(f"report: {md}\n        {js}", flush=True)
    return report


@parser.wrap()
def _main(cfg: PaperEvalConfig) -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    try:
        run_paper_eval(cfg)
    except UsageError as exc:
        print(f"claw-paper-eval: error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    except StageFailed as exc:
        raise SystemExit(f"claw-paper-eval: stage failed\n{exc}\nFix the cause and rerun the same command to resume.") from None


def _bracket_lists(argv: list[str]) -> list[str]:
    """`--envs=a,b` → `--envs=[a,b]`, the same for `--demo_counts` and `--rows` (draccus wants a list literal)."""
    out = []
    for a in argv:
        for name in ("--envs=", "--demo_counts=", "--rows="):
            if a.startswith(name) and not a[len(name):].startswith("["):
                a = f"{name}[{a[len(name):]}]"
        out.append(a)
    return out


def main(argv: list[str] | None = None) -> None:
    """Console script `claw-paper-eval`; bare boolean flags (`--dry_run`) are accepted as `--dry_run=true`."""
    args = sys.argv[1:] if argv is None else list(argv)
    sys.argv = [sys.argv[0], *_bracket_lists(expand_bare_flags(args, ("dry_run", "verbose")))]
    _main()


if __name__ == "__main__":
    main()
