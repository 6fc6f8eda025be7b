"""One row of the "What made scratch learn" table (docs/log/2026-12-16-act-scratch.md): scratch ACT on
the teleop demos.

Records (or reuses, cached under --cache) the demos of a task with `claw-sim-record` exactly as
`claw-demo` does (seeds from 0), trains `claw_act --policy.stage=scratch` with `lerobot-train` on
them (the claw-demo cpu preset's ACT flags unless --base is given, then the extra flags), evaluates
the last checkpoint with `lerobot-eval` on N seeds from --eval_seed (default 2000: disjoint from the
demos' 0.., claw-demo's eval 1000.. and play's 100000..) and prints the mean progress ± SEM, n, the
per-trial scores and the train / eval wall and CPU times (the CPU time is the steadier figure on a shared machine). One command per row, e.g.

    OMP_NUM_THREADS=1 .venv/bin/python experiments/probe_act_scratch.py --task push_duck --steps 300 \
        --n 20 --name base -- --policy.backbone_layer=layer2

Everything after `--` is passed to lerobot-train (later flags win over the preset's). Results are
appended as JSON lines to <cache>/results.jsonl.

`--pretrain_videos N` gives Table 3's image oracle (issue 37) instead of scratch: N teleop episodes
of the task recorded on seeds from `--pretrain_seed` (300000..: disjoint from the demos, every
evaluation and play) pretrain `claw_act --policy.stage=pretrain --policy.pretrain_targets=actions`
on their true actions for `--pretrain_steps` (cached per task, layout, N and steps), then
`--policy.stage=finetune` (the encoder frozen, the paper's protocol) trains on the demos for
--steps; the extra flags after `--` go to the fine-tune (e.g. `--policy.freeze_backbone=false`).

    OMP_NUM_THREADS=1 .venv/bin/python experiments/probe_act_scratch.py --task push_duck --layout wide \
        --n 100 --pretrain_videos 200 --name oracle200 --video_backend torchcodec
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "pipeline"))

from claw_pipeline.demo.presets import get_preset  # noqa: E402
from claw_pipeline.demo.report import read_progress_scores  # noqa: E402

BIN = Path(sys.executable).parent


CPU_S: dict[str, float] = {}


def run(cmd: list[str], log: Path) -> float:
    """Runs `cmd` with its output in `log`; returns its wall time (its CPU time goes to CPU_S[log.stem])."""
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "HF_HUB_OFFLINE": "1",
           "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1"), "PYTHONUNBUFFERED": "1"}
    t = time.perf_counter()
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    with open(log, "w") as fh:
        rc = subprocess.call(cmd, stdout=fh, stderr=subprocess.STDOUT, env=env)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    CPU_S[log.stem] = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    if rc != 0:
        sys.exit(f"`{' '.join(cmd)}` exited {rc}; see {log}\n" + log.read_text()[-3000:])
    return time.perf_counter() - t


def pretrain_oracle(args, p, cache: Path, batch: int) -> Path:
    """Records the task videos (with their actions) and pretrains the oracle on them, once per
    task, layout, N and steps; returns its checkpoint."""
    seeds = range(args.pretrain_seed, args.pretrain_seed + 3 * args.pretrain_videos)  # the recorder's attempts
    if set(seeds) & (set(range(3 * (args.demos or p.demo_episodes))) | set(range(args.eval_seed, args.eval_seed + args.n))):
        sys.exit(f"--pretrain_seed={args.pretrain_seed}: the task videos' seeds overlap the demos or the evaluation")
    steps = args.pretrain_steps or p.pretrain_steps
    name = f"{args.task}_{args.layout}_videos{args.pretrain_videos}_from{args.pretrain_seed}"
    videos, repo = cache / name, f"local/claw_task_videos_{args.task}"
    if not (videos / "meta" / "info.json").exists():
        t = run([str(BIN / "claw-sim-record"), f"--task={args.task}", f"--episodes={args.pretrain_videos}",
                 f"--seed={args.pretrain_seed}", f"--repo_id={repo}", f"--root={videos}", f"--layout={args.layout}"],
                cache / f"record_{name}.log")
        print(f"recorded {args.pretrain_videos} task videos of {args.task} in {t:.0f} s")
    run_dir = cache / "pretrain" / f"{name}_steps{steps}"
    ckpt = run_dir / "train" / "checkpoints" / "last" / "pretrained_model"
    if not ckpt.exists():
        run_dir.mkdir(parents=True, exist_ok=True)
        t = run([str(BIN / "lerobot-train"), "--policy.type=claw_act", "--policy.stage=pretrain",
                 "--policy.pretrain_targets=actions", "--policy.pretrained_backbone_weights=null", *p.act_args,
                 f"--dataset.repo_id={repo}", f"--dataset.root={videos}", f"--dataset.video_backend={args.video_backend}",
                 f"--output_dir={run_dir / 'train'}", f"--steps={steps}", f"--batch_size={batch}", f"--save_freq={steps}",
                 f"--log_freq={max(1, min(100, steps // 10))}", "--num_workers=0", f"--seed={args.seed}",
                 "--policy.device=cpu", "--policy.push_to_hub=false", "--wandb.enable=false"], run_dir / "pretrain.log")
        print(f"pretrained the oracle on {args.pretrain_videos} task videos, {steps} steps, in {t:.0f} s")
    return ckpt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="push_duck")
    ap.add_argument("--name", required=True, help="row name (output folder under --cache/runs)")
    ap.add_argument("--steps", type=int, default=None, help="optimiser steps (default: the preset's scratch_steps)")
    ap.add_argument("--batch_size", type=int, default=None, help="default: the preset's act_batch_size")
    ap.add_argument("--n", type=int, default=20, help="evaluation trials")
    ap.add_argument("--eval_seed", type=int, default=2000)
    ap.add_argument("--eval_batch_size", type=int, default=5)
    ap.add_argument("--demos", type=int, default=None, help="default: the preset's demo_episodes")
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--base", choices=("preset", "none"), default="preset",
                    help="start from the preset's act_args (default) or from claw_act's defaults")
    ap.add_argument("--seed", type=int, default=1000, help="lerobot-train seed (claw-demo's)")
    ap.add_argument("--cache", type=Path, default=Path("/tmp/probe_act"))
    ap.add_argument("--from_run", default=None,
                    help="reuse the checkpoint of this earlier row (its --name) instead of training: for "
                         "inference-only levers such as n_action_steps or temporal ensembling (--eval_args)")
    ap.add_argument("--eval_args", default="", help="extra lerobot-eval flags, space-separated "
                    "(e.g. '--policy.n_action_steps=1 --policy.temporal_ensemble_coeff=0.01')")
    ap.add_argument("--video_backend", default="pyav", help="LeRobot decoder for training (pyav | torchcodec)")
    ap.add_argument("--layout", default="wide", help="claw_sim layout family of the demos and the evaluation (wide | table)")
    ap.add_argument("--pretrain_videos", type=int, default=0, help="task episodes to pretrain the oracle on (0: scratch)")
    ap.add_argument("--pretrain_seed", type=int, default=300_000)
    ap.add_argument("--pretrain_steps", type=int, default=None, help="default: the preset's pretrain_steps")
    ap.add_argument("extra", nargs="*", help="extra lerobot-train flags (after --)")
    args = ap.parse_args()

    p = get_preset(args.preset)
    steps = args.steps or p.scratch_steps
    batch = args.batch_size or p.act_batch_size
    demos = args.demos or p.demo_episodes
    cache = args.cache
    cache.mkdir(parents=True, exist_ok=True)
    repo = f"local/claw_demo_{args.task}"
    data = cache / (f"demos_{args.task}" if demos == 20 else f"demos_{args.task}_{demos}")
    if args.layout != "wide":
        data = data.with_name(f"{data.name}_{args.layout}")
    if not (data / "meta" / "info.json").exists():
        t = run([str(BIN / "claw-sim-record"), f"--task={args.task}", f"--episodes={demos}", f"--repo_id={repo}",
                 f"--root={data}", f"--layout={args.layout}"], cache / f"record_{args.task}_{args.layout}.log")
        print(f"recorded {demos} demos of {args.task} in {t:.0f} s")

    out = cache / "runs" / f"{args.task}_{args.name}"
    if out.exists():
        sys.exit(f"{out} exists: pick another --name or remove it")
    out.mkdir(parents=True)
    policy = ["--policy.type=claw_act", "--policy.stage=scratch", "--policy.pretrained_backbone_weights=null",
              *(p.act_args if args.base == "preset" else ()), *args.extra]
    common = [f"--dataset.repo_id={repo}", f"--dataset.root={data}", f"--dataset.video_backend={args.video_backend}",
              f"--output_dir={out / 'train'}", f"--steps={steps}", f"--batch_size={batch}", f"--save_freq={steps}",
              f"--log_freq={max(1, min(100, steps // 10))}", "--num_workers=0", f"--seed={args.seed}",
              "--policy.device=cpu", "--policy.push_to_hub=false", "--wandb.enable=false"]
    train = [str(BIN / "lerobot-train"), *policy, *common]
    if args.pretrain_videos:
        pre_ckpt = pretrain_oracle(args, p, cache, batch)
        train = [str(BIN / "lerobot-train"), f"--policy.path={pre_ckpt}", "--policy.stage=finetune", *args.extra, *common]
    if args.from_run:
        src = cache / "runs" / f"{args.task}_{args.from_run}"
        ckpt = src / "train" / "checkpoints" / "last" / "pretrained_model"
        prev = [json.loads(line) for line in open(cache / "results.jsonl")]
        prev = next(r for r in prev if r["task"] == args.task and r["name"] == args.from_run)
        t_train, CPU_S["train"] = prev["train_s"], prev.get("train_cpu_s", float("nan"))
        steps, batch, args.extra = prev["steps"], prev["batch"], prev["extra"]
    else:
        t_train = run(train, out / "train.log")
        ckpt = out / "train" / "checkpoints" / "last" / "pretrained_model"
    evalc = [str(BIN / "lerobot-eval"), f"--policy.path={ckpt}", "--env.type=claw_ur5", f"--env.task={args.task}",
             f"--env.layout={args.layout}", f"--eval.n_episodes={args.n}", f"--eval.batch_size={min(args.eval_batch_size, args.n)}",
             "--eval.use_async_envs=false", "--policy.device=cpu", f"--seed={args.eval_seed}",
             f"--output_dir={out / 'eval'}", *args.eval_args.split()]
    t_eval = run(evalc, out / "eval.log")
    scores = read_progress_scores(out / "eval" / "eval_info.json")
    n = len(scores)
    mean = sum(scores) / n
    sd = math.sqrt(sum((s - mean) ** 2 for s in scores) / (n - 1)) if n > 1 else 0.0
    sem = sd / math.sqrt(n)
    row = {"task": args.task, "name": args.name, "steps": steps, "batch": batch, "extra": args.extra,
           "base": args.base, "layout": args.layout, "video_backend": args.video_backend, "from_run": args.from_run, "eval_args": args.eval_args, "mean": mean, "sd": sd, "sem": sem, "n": n, "scores": scores,
           "eval_seed": args.eval_seed, "pretrain_videos": args.pretrain_videos,
           "pretrain_steps": (args.pretrain_steps or p.pretrain_steps) if args.pretrain_videos else None, "train_s": round(t_train, 1), "eval_s": round(t_eval, 1),
           "train_cpu_s": round(CPU_S["train"], 1), "eval_cpu_s": round(CPU_S["eval"], 1),
           "command": " ".join(["experiments/probe_act_scratch.py", *sys.argv[1:]])}
    with open(cache / "results.jsonl", "a") as fh:
        fh.write(json.dumps(row) + "\n")
    print(f"{args.task} {args.name}: progress {mean:.2f} ± {sem:.2f} (SEM, sd {sd:.2f}, n={n}, seeds "
          f"{args.eval_seed}..{args.eval_seed + n - 1}) train {t_train:.0f} s wall / {CPU_S['train']:.0f} s CPU, "
          f"eval {t_eval:.0f} s wall / {CPU_S['eval']:.0f} s CPU")
    print("scores:", " ".join(f"{s:g}" for s in scores))


if __name__ == "__main__":
    main()
