"""`claw-paper-eval`: one of the paper's benchmark tables, data → training → evaluation, in one command.

    claw-paper-eval --table=7 --preset=quick --output_dir=/tmp/t7      # every stage, tiny sizes (minutes)
    claw-paper-eval --table=7 --preset=cpu --output_dir=outputs/table7 # ≤ 60 min on 2 cores (estimate)
    claw-paper-eval --table=7 --preset=gpu --output_dir=outputs/table7_gpu
    claw-paper-eval --table=7 --preset=quick --envs=procgen_jumper --output_dir=/tmp/t7j

Table 7 (controllability): per env, `claw-record-env` writes the image-only training video (seeds
from 0) and held-out video (seeds from 900,000); `lerobot-train --policy.type=claw` trains CLAW and
CLAW No-Adv (`--policy.adversarial=false`) once per seed; `claw-diagnose` measures PSNR and ΔPSNR of
each checkpoint on the held-out video. `report.md` / `report.json` hold the table in the paper's
layout with the paper's figures beside ours. Every step is a public command run by claw-demo's
`StageRunner`: rerun the same command to resume (finished stages are skipped, an interrupted one is
redone). Table 1 is not implemented yet (issue 12).
"""

import json
import logging
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from lerobot.configs import parser

from claw_pipeline.paper_presets import EVAL_SEED, TABLE7_ENVS, TABLE7_ROWS, TRAIN_SEED, Table7Preset, get_table7_preset
from claw_pipeline.paper_tables import build_table7, dataset_summary, render_table7, write_table_report
from claw_pipeline.stages import Stage, StageFailed, StageRunner, cli, expand_bare_flags

CKPT = Path("checkpoints/last/pretrained_model")
TABLES = {7: "controllability: PSNR and ΔPSNR (Crafter, Procgen Climber / Jumper / Ninja)"}
NOT_YET = {1: "latent BC + nearest-neighbour action lookup (Crafter, OGBench Scene)"}
RUN_FILE = "paper_eval_run.json"


class UsageError(ValueError):
    """A bad flag: printed as `claw-paper-eval: error: ...`, exit 2."""


@dataclass
class PaperEvalConfig:
    # Which paper table: 7 (controllability). 1 is not implemented yet (issue 12).
    table: int | None = None
    # Size preset: quick (smoke test) | cpu (≤ 60 min on 2 cores, estimated) | gpu (the paper's data sizes).
    preset: str = "cpu"
    # Where everything goes (datasets/, train/, diagnostics/, logs/, report.md, report.json).
    output_dir: Path = Path("outputs/claw-paper-eval")
    # Columns to run (default: all of the table's): `--envs=procgen_jumper` or `--envs=[crafter,procgen_ninja]`.
    envs: list[str] = field(default_factory=lambda: list(TABLE7_ENVS))
    # Overrides of the preset (null = the preset's value).
    train_episodes: int | None = None
    crafter_train_episodes: int | None = None
    eval_episodes: int | None = None
    claw_steps: int | None = None
    batch_size: int | None = None
    seeds: list[int] | None = None
    num_samples: int | None = None
    device: str | None = None
    jobs: int | None = None
    # Stage names to run again even if they finished.
    redo: list[str] = field(default_factory=list)
    verbose: bool = False
    dry_run: bool = False

    def resolved(self) -> Table7Preset:
        if self.table is None:
            raise UsageError(f"--table is required: one of {sorted(TABLES)}")
        if self.table in NOT_YET:
            raise UsageError(f"--table={self.table} ({NOT_YET[self.table]}) is not implemented yet; see issue 12. "
                             f"Implemented: {', '.join(f'--table={t} ({d})' for t, d in TABLES.items())}")
        if self.table not in TABLES:
            raise UsageError(f"--table={self.table} is not a table claw-paper-eval runs; choose one of {sorted(TABLES)}")
        try:
            p = get_table7_preset(self.preset)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
        bad = [e for e in self.envs if e not in TABLE7_ENVS]
        if bad or not self.envs or len(set(self.envs)) != len(self.envs):
            raise UsageError(f"--envs={self.envs}: give a non-empty subset of {list(TABLE7_ENVS)}, each once")
        p = p.with_overrides(train_episodes=self.train_episodes, crafter_train_episodes=self.crafter_train_episodes,
                             eval_episodes=self.eval_episodes, claw_steps=self.claw_steps, batch_size=self.batch_size, num_samples=self.num_samples,
                             device=self.device, jobs=self.jobs, seeds=tuple(self.seeds) if self.seeds else None)
        for name in ("train_episodes", "crafter_train_episodes", "eval_episodes", "claw_steps", "batch_size", "num_samples", "jobs"):
            if getattr(p, name) < 1:
                raise UsageError(f"--{name}={getattr(p, name)} must be at least 1")
        if len(set(p.seeds)) != len(p.seeds):
            raise UsageError(f"--seeds={list(p.seeds)} repeats a seed")
        return p


class Table7Pipeline:
    """The stage list of one Table 7 run; every path of the run is an attribute here."""

    def __init__(self, cfg: PaperEvalConfig):
        self.cfg, self.p = cfg, cfg.resolved()
        self.envs = [e for e in TABLE7_ENVS if e in cfg.envs]  # the paper's column order
        self.root = Path(cfg.output_dir).resolve()
        d = self.root / "datasets"
        self.train_data = {e: (f"local/t7_{e}_train", d / f"{e}_train") for e in self.envs}
        self.eval_data = {e: (f"local/t7_{e}_heldout", d / f"{e}_heldout") for e in self.envs}
        self.runs = {row: {e: {s: self.root / "train" / f"{row}_{e}_s{s}" for s in self.p.seeds} for e in self.envs}
                     for row in TABLE7_ROWS}
        self.diagnostics = {row: {e: {s: self.root / "diagnostics" / f"{row}_{e}_s{s}.json" for s in self.p.seeds}
                                  for e in self.envs} for row in TABLE7_ROWS}

    def _record(self, env: str, repo: str, root: Path, episodes: int, seed: int) -> list[str]:
        return [cli("claw-record-env"), f"--env={env}", "--mode=train", f"--episodes={episodes}", f"--seed={seed}",
                f"--repo_id={repo}", f"--root={root}",
                *([f"--max_steps={self.p.max_steps}"] if self.p.max_steps else [])]

    def _train(self, row: str, env: str, seed: int) -> list[str]:
        out, (repo, root), steps = self.runs[row][env][seed], self.train_data[env], self.p.claw_steps
        return [cli("lerobot-train"), "--policy.type=claw", *self.p.claw_args, *TABLE7_ROWS[row],
                f"--policy.adversarial_steps={steps}",  # δ reaches its cap at the end, as claw-demo
                f"--dataset.repo_id={repo}", f"--dataset.root={root}", f"--output_dir={out}", f"--steps={steps}",
                f"--batch_size={self.p.batch_size}", f"--save_freq={steps}", f"--log_freq={max(1, min(100, steps // 10))}",
                "--num_workers=0", f"--seed={seed}", f"--policy.device={self.p.device}", "--policy.push_to_hub=false",
                "--wandb.enable=false"]

    def _diagnose(self, row: str, env: str, seed: int) -> list[str]:
        repo, root = self.eval_data[env]
        return [cli("claw-diagnose"), f"--policy.path={self.runs[row][env][seed] / CKPT}", f"--dataset.repo_id={repo}",
                f"--dataset.root={root}", f"--num_samples={self.p.num_samples}", "--seed=0",
                f"--policy.device={self.p.device}", f"--output={self.diagnostics[row][env][seed]}"]

    def stages(self) -> list[Stage]:
        p, s = self.p, []
        for e in self.envs:
            n = p.crafter_train_episodes if e == "crafter" else p.train_episodes
            repo, root = self.train_data[e]
            s.append(Stage(f"record_train_{e}", f"record {n} training episodes ({e}, seeds from {TRAIN_SEED})", root,
                           self._record(e, repo, root, n, TRAIN_SEED), check=_dataset_check(root)))
            repo, root = self.eval_data[e]
            s.append(Stage(f"record_heldout_{e}", f"record {p.eval_episodes} held-out episodes ({e}, seeds from {EVAL_SEED})",
                           root, self._record(e, repo, root, p.eval_episodes, EVAL_SEED), check=_dataset_check(root)))
        for e in self.envs:
            for row in TABLE7_ROWS:
                for seed in p.seeds:
                    run = self.runs[row][e][seed]
                    s.append(Stage(f"train_{row}_{e}_s{seed}", f"train {row} on {e} ({p.claw_steps} steps, seed {seed})",
                                   run, self._train(row, e, seed), check=_ckpt_check(run), deps=(f"record_train_{e}",)))
                    out = self.diagnostics[row][e][seed]
                    s.append(Stage(f"diagnose_{row}_{e}_s{seed}", f"claw-diagnose {row} on held-out {e} (seed {seed})",
                                   out, self._diagnose(row, e, seed), check=_diagnose_check(out),
                                   deps=(f"train_{row}_{e}_s{seed}", f"record_heldout_{e}")))
        return s

    def paths(self) -> dict[str, str]:
        out = {f"training video ({e})": str(self.train_data[e][1]) for e in self.envs}
        out.update({f"held-out video ({e})": str(self.eval_data[e][1]) for e in self.envs})
        for row, per_env in self.runs.items():
            for e, per_seed in per_env.items():
                for seed, run in per_seed.items():
                    out[f"{row} checkpoint ({e}, seed {seed})"] = str(run / CKPT)
        out["logs"] = str(self.root / "logs")
        return out

    def protocol(self) -> dict[str, str]:
        p = self.p
        return {
            "train_seed": f"{TRAIN_SEED} (episode i from seed {TRAIN_SEED} + i)",
            "eval_seed": f"{EVAL_SEED} (held-out episode i from seed {EVAL_SEED} + i: other levels / worlds)",
            "training": f"lerobot-train --policy.type=claw {' '.join(p.claw_args)}, {p.claw_steps} steps, batch "
                        f"{p.batch_size}, seeds {list(p.seeds)}; No-Adv adds --policy.adversarial=false",
            "measure": f"claw-diagnose --num_samples={p.num_samples} --seed=0: PSNR = psnr_rollout (o_i + latents the LAM "
                       "infers from the true clip), ΔPSNR = psnr_rollout − psnr_random (random unit latents), at the model "
                       "resolution, on [0, 1] images",
            "device": p.device,
        }


def _dataset_check(root: Path):
    def check() -> None:
        info = Path(root) / "meta" / "info.json"
        if not info.is_file() or json.loads(info.read_text()).get("total_frames", 0) <= 0:
            raise FileNotFoundError(f"no LeRobotDataset with frames at {root}")
    return check


def _ckpt_check(run: Path):
    def check() -> None:
        if not (run / CKPT / "model.safetensors").is_file():
            raise FileNotFoundError(f"no checkpoint weights at {run / CKPT}")
    return check


def _diagnose_check(path: Path):
    def check() -> None:
        from claw_pipeline.paper_tables import read_diagnostics

        read_diagnostics(path)
    return check


def _check_run_file(root: Path, cfg: PaperEvalConfig, p: Table7Preset) -> None:
    """A folder belongs to one table and one set of sizes: refuse to mix (more --envs is fine)."""
    settings = {"table": cfg.table, "preset": p.name, "train_episodes": p.train_episodes,
                "crafter_train_episodes": p.crafter_train_episodes, "eval_episodes": p.eval_episodes,
                "max_steps": p.max_steps, "claw_steps": p.claw_steps, "claw_args": list(p.claw_args),
                "batch_size": p.batch_size, "num_samples": p.num_samples}
    path = root / RUN_FILE
    if path.is_file():
        before = json.loads(path.read_text())
        diff = {k: (before.get(k), v) for k, v in settings.items() if before.get(k) != v}
        if diff:
            raise UsageError(f"{root} holds a run with other settings ({diff}, before → now); "
                             "use a new --output_dir or the same flags")
    else:
        root.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(settings, indent=2))


def run_paper_eval(cfg: PaperEvalConfig) -> dict:
    start = time.perf_counter()
    pipe = Table7Pipeline(cfg)
    stages = pipe.stages()
    if cfg.dry_run:
        for i, st in enumerate(stages, 1):
            print(f"[{i}/{len(stages)}] {st.name}: {st.title}\n    $ {' '.join(st.command or [])}")
        return {}
    _check_run_file(pipe.root, cfg, pipe.p)
    for sub in ("datasets", "train", "diagnostics"):
        (pipe.root / sub).mkdir(parents=True, exist_ok=True)
    jobs = pipe.p.jobs
    print(f"claw-paper-eval: Table {cfg.table}, preset {pipe.p.name}, envs {pipe.envs}, {len(stages)} stages, "
          f"{jobs} at a time, output {pipe.root}", flush=True)
    if pipe.p.device == "cpu":
        # As claw-demo: more OpenMP threads than cores/jobs make the children spin-wait on each other.
        os.environ.setdefault("OMP_NUM_THREADS", str(max(1, (os.cpu_count() or 1) // jobs)))
    results = StageRunner(pipe.root, verbose=cfg.verbose, redo=set(cfg.redo), jobs=jobs).run_all(stages)
    data = {e: {"train": dataset_summary(pipe.train_data[e][1]), "eval": dataset_summary(pipe.eval_data[e][1])}
            for e in pipe.envs}
    report = build_table7(
        preset=pipe.p.name, envs=pipe.envs, seeds=list(pipe.p.seeds), diagnostics=pipe.diagnostics, data=data,
        protocol=pipe.protocol(),
        stages=[{"name": r.name, "title": r.title, "status": r.status, "wall_s": r.wall_s} for r in results],
        paths=pipe.paths(), total_wall_s=time.perf_counter() - start,
    )
    js, md = write_table_report(report, pipe.root, render_table7)
    print("\n" + render_table7(report))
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


def _bracket_envs(argv: list[str]) -> list[str]:
    """`--envs=a,b` → `--envs=[a,b]` (draccus wants a list literal)."""
    out = []
    for a in argv:
        if a.startswith("--envs=") and not a[len("--envs="):].startswith("["):
            a = f"--envs=[{a[len('--envs='):]}]"
        out.append(a)
    return out


def main(argv: list[str] | None = None) -> None:
    """Console script `claw-paper-eval`; bare boolean flags (`--dry_run`) are accepted as `--dry_run=true`."""
    args = sys.argv[1:] if argv is None else list(argv)
    sys.argv = [sys.argv[0], *_bracket_envs(expand_bare_flags(args, ("dry_run", "verbose")))]
    _main()


if __name__ == "__main__":
    main()
