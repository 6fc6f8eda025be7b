"""Table 3 of `claw-paper-eval` (latent-action pretraining on the UR5 tasks), by the paper's protocol.

1. The LAMs train on action-free video: robot and "hand" play (`claw-sim-record --mode=play`, merged
   with `lerobot-edit-dataset`), one `lerobot-train --policy.type=claw` per row and seed: CLAW, CLAW
   No-Adv (`--policy.adversarial=false`), LAPA's VQ LAM (`--policy.objective=lapo`) and AdaWorld's
   β-VAE LAM (`--policy.objective=adaworld`).
2. Expert videos of the three tasks are recorded by the scripted teleoperator on the evaluation's
   layout family, on seeds of their own, merged, and stripped of `action` and `observation.state`:
   the action-free task videos. `claw-relabel` writes each LAM's latents into them.
3. ACT (`claw_act --policy.stage=pretrain`) is pretrained on each row's latents; the Oracle on the
   same videos' true actions (`--policy.pretrain_targets=actions`); the `claw_play` row on CLAW's
   latents of the play instead.
4. Per task, K action-labelled demos (seeds from 0) fine-tune every pretrained ACT with its encoder
   frozen (`--policy.stage=finetune`); Scratch trains the same ACT on the demos alone for the same
   steps. `lerobot-eval` plays every row on the same evaluation seeds, so the rows are paired.

The checks stage reads the seeds every recorder kept (`meta/claw_sim_record.json`) and fails if two
kinds of episode share one, or if the task videos still carry an action.
"""

from __future__ import annotations

import json
from pathlib import Path

from claw_pipeline.common.checks import CKPT, ckpt_check, dataset_check
from claw_pipeline.common.datasets import merge_command, same_robot_type
from claw_pipeline.common.stages import Stage, cli
from claw_pipeline.paper_eval.shared import (
    UsageError,
    load_preset,
    refuse_flags,
    require_positive,
    select_envs,
    train_options,
)
from claw_pipeline.paper_eval.table3.presets import (
    DEMO_SEED,
    EVAL_SEED,
    LAM_ROWS,
    PLAY_SEEDS,
    PRIMARY_ROWS,
    ROWS,
    TABLE3_TASKS,
    UNFROZEN_ROWS,
    VIDEO_SEED,
    Table3Preset,
    get_table3_preset,
    overlapping_seeds,
    seed_ranges,
)
from claw_pipeline.paper_eval.table3.report import build_table3, read_trials, render_table3

TITLE = "latent-action pretraining of ACT on the UR5 tasks (Push, Cover, Push-Cover)"
IMAGENET_WEIGHTS = "ResNet18_Weights.IMAGENET1K_V1"
# Table 7's and Table 2's flags that Table 3 has no use for.
NOT_FLAGS = ("train_episodes", "crafter_train_episodes", "num_samples", "problems", "lookup_episodes", "bc_steps")
SEEDS_FILE = "seeds.json"
# The LAMs whose latents are not unit-norm (LAPO's VQ codes, AdaWorld's β-VAE means): claw_act's
# latent pretraining is a unit-sphere head on IDENTITY-normalised targets, so these are pretrained
# as plain MEAN_STD-normalised regression targets (`--policy.pretrain_targets=actions`).
NON_UNIT_LATENTS = ("lapa", "adaworld")


def resolve(cfg) -> Table3Preset:
    """The preset with the command line's overrides, checked (`cfg` is a PaperEvalConfig)."""
    p = load_preset(get_table3_preset, cfg.preset)
    select_envs(cfg.envs, TABLE3_TASKS)
    refuse_flags(cfg, NOT_FLAGS, 3, hint=" (Table 3 takes --task_videos, --demo_counts, --pretrain_steps, "
                                         "--finetune_steps, --eval_episodes, --claw_steps, --seeds, --baseline_seeds)")
    p = p.with_overrides(
        task_videos=cfg.task_videos, claw_steps=cfg.claw_steps, pretrain_steps=cfg.pretrain_steps,
        finetune_steps=cfg.finetune_steps, eval_episodes=cfg.eval_episodes, device=cfg.device, jobs=cfg.jobs,
        claw_batch_size=cfg.batch_size, demo_counts=tuple(cfg.demo_counts) if cfg.demo_counts else None,
        seeds=tuple(cfg.seeds) if cfg.seeds else None,
        baseline_seeds=tuple(cfg.baseline_seeds) if cfg.baseline_seeds else None)
    if cfg.eval_episodes is not None:  # one --eval_episodes: every row as many trials
        p = p.with_overrides(baseline_eval_episodes=cfg.eval_episodes)
    require_positive(p, ("play_episodes", "task_videos", "claw_steps", "claw_batch_size", "pretrain_steps",
                         "finetune_steps", "act_batch_size", "eval_episodes", "baseline_eval_episodes", "jobs"))
    if any(k < 1 for k in p.demo_counts) or len(set(p.demo_counts)) != len(p.demo_counts):
        raise UsageError(f"--demo_counts={list(p.demo_counts)}: give distinct numbers of demos, each at least 1")
    for flag, seeds in (("seeds", p.seeds), ("baseline_seeds", p.baseline_seeds)):
        if not seeds or len(set(seeds)) != len(seeds):
            raise UsageError(f"--{flag}={list(seeds)}: give at least one seed, each once")
    if not set(p.curve_seeds) <= set(p.seeds):
        p = p.with_overrides(curve_seeds=p.seeds[:1])
    clash = overlapping_seeds(seed_ranges(p))
    if clash:
        raise UsageError("these sizes make two kinds of episode share seeds (the demos, task videos, play and "
                         "evaluation must be different layouts): "
                         + "; ".join(f"{a} and {b} on {lo}..{hi}" for a, b, lo, hi in clash))
    return p


def select_rows(given) -> tuple[str, ...]:
    """`--rows`: a subset of the table's rows that holds Scratch (every test is against it); default all."""
    rows = list(given) if given else list(ROWS)
    if any(r not in ROWS for r in rows) or len(set(rows)) != len(rows) or "scratch" not in rows:
        raise UsageError(f"--rows={rows}: give a subset of {list(ROWS)}, each once, with scratch in it")
    return tuple(r for r in ROWS if r in rows)


def row_seeds(p: Table3Preset, row: str) -> tuple[int, ...]:
    """The training seeds of one row of the table (the primary rows get `seeds`)."""
    return p.seeds if row in PRIMARY_ROWS else p.baseline_seeds


class Table3Pipeline:
    """The stage list of one Table 3 run; every path of the run is an attribute here."""

    def __init__(self, cfg):
        self.cfg, self.p = cfg, resolve(cfg)
        self.rows = select_rows(getattr(cfg, "rows", None))
        p = self.p
        self.envs = self.tasks = [t for t in TABLE3_TASKS if t in (cfg.envs or TABLE3_TASKS)]
        self.root = Path(cfg.output_dir).resolve()
        d, t = self.root / "datasets", self.root / "train"
        self.play = {emb: (f"local/t3_play_{emb}", d / f"play_{emb}") for emb in PLAY_SEEDS}
        self.merged_play = ("local/t3_play", d / "play")
        self.videos_with_actions = {task: (f"local/t3_videos_{task}", d / f"videos_{task}") for task in self.tasks}
        # One task: its recording is the pretraining set; several: merged first.
        self.videos_merged = (self.videos_with_actions[self.tasks[0]] if len(self.tasks) == 1
                              else ("local/t3_videos_with_actions", d / "videos_with_actions"))
        self.videos = ("local/t3_videos", d / "videos")  # action-free: action and state removed
        self.demos = {(task, k): (f"local/t3_demos_{task}_k{k}", d / f"demos_{task}_k{k}")
                      for task in self.tasks for k in p.demo_counts}
        # Every (row, task, K, seed) fine-tuned and evaluated; the LAMs, latents and pretrained ACTs they need.
        self.trials = self._trials()
        lam_seeds = {row: sorted({s for r, _, _, s in self.trials if _lam_of(r) == row}) for row in LAM_ROWS}
        self.lams = {(row, s): t / f"lam_{row}_s{s}" for row, seeds in lam_seeds.items() for s in seeds}
        pretrained = sorted({(_pretrain_of(r), s) for r, _, _, s in self.trials if r != "scratch"})
        self.latents = {(row, s): (f"local/t3_latent_{row}_s{s}", d / f"latent_{row}_s{s}") for row, s in pretrained
                        if row != "oracle"}
        self.pretrains = {(row, s): t / f"pretrain_{row}_s{s}" for row, s in pretrained}
        self.finetunes = {key: t / "finetune_{}_{}_k{}_s{}".format(*key) for key in self.trials}
        self.evals = {key: self.root / "eval" / "{}_{}_k{}_s{}".format(*key) for key in self.trials}
        self.seeds_file = self.root / SEEDS_FILE

    def _trials(self) -> list[tuple[str, str, int, int]]:
        """Every (row, task, K, seed) that is fine-tuned and evaluated: the table at the largest K, the
        unfrozen variants, the curve's lower K for the primary rows."""
        p, out = self.p, []
        for task in self.tasks:
            out += [(row, task, p.k, s) for row in self.rows for s in row_seeds(p, row)]
            if p.unfrozen:
                out += [(f"{row}_unfrozen", task, p.k, s) for row in UNFROZEN_ROWS if row in self.rows
                        for s in p.baseline_seeds]
            if task in p.curve_tasks:
                out += [(row, task, k, s) for k in sorted(p.demo_counts) if k != p.k for row in PRIMARY_ROWS
                        if row in self.rows for s in p.curve_seeds]
        return out

    def eval_episodes(self, row: str) -> int:
        p = self.p
        return p.eval_episodes if row in PRIMARY_ROWS else p.baseline_eval_episodes

    # --- command builders -------------------------------------------------------------------------
    def _train(self, out: Path, dataset: tuple[str, Path], steps: int, batch: int, seed: int, policy: list[str],
               workers: int = 0) -> list[str]:
        opts = train_options(out, steps, batch, seed, self.p.device)
        if workers:
            opts = [o if not o.startswith("--num_workers=") else f"--num_workers={workers}" for o in opts]
        return [cli("lerobot-train"), *policy, f"--dataset.repo_id={dataset[0]}", f"--dataset.root={dataset[1]}", *opts]

    def _act(self, stage: str) -> list[str]:
        backbone = IMAGENET_WEIGHTS if self.p.imagenet_backbone else "null"
        return ["--policy.type=claw_act", f"--policy.stage={stage}", *self.p.act_args,
                f"--policy.pretrained_backbone_weights={backbone}"]

    def _use_state(self) -> str:
        """ACT's `use_state` in the preset's flags (the last one given; ACT's default true)."""
        value = "true"
        for arg in self.p.act_args:
            if arg.startswith("--policy.use_state="):
                value = arg.split("=", 1)[1].strip().lower()
        return "true" if value in ("true", "1", "yes") else "false"

    def _record(self, args: list[str], repo: str, root: Path) -> list[str]:
        return [cli("claw-sim-record"), *args, f"--repo_id={repo}", f"--root={root}"]

    def _eval(self, key: tuple[str, str, int, int]) -> list[str]:
        row, task, k, _ = key
        n, p = self.eval_episodes(row), self.p
        return [cli("lerobot-eval"), f"--policy.path={self.finetunes[key] / CKPT}", "--env.type=claw_ur5",
                f"--env.task={task}", f"--env.layout={p.layout}", f"--eval.n_episodes={n}",
                f"--eval.batch_size={min(p.eval_batch_size, n)}", "--eval.use_async_envs=false",
                f"--policy.device={p.device}", f"--seed={EVAL_SEED}", f"--output_dir={self.evals[key]}",
                *([f"--env.episode_length={p.eval_episode_length}"] if p.eval_episode_length else [])]

    # --- stages -------------------------------------------------------------------------------------
    def stages(self) -> list[Stage]:
        s = self._data_stages()
        s += self._lam_stages()
        s += self._pretrain_stages()
        s += self._finetune_and_eval_stages()
        return s

    def _data_stages(self) -> list[Stage]:
        p, s = self.p, []
        for emb, (repo, root) in self.play.items():
            s.append(Stage(f"record_play_{emb}", f"record {p.play_episodes} action-free play episodes ({emb})", root,
                           self._record(["--mode=play", f"--embodiment={emb}", f"--episodes={p.play_episodes}",
                                         f"--play_steps={p.play_steps}", f"--seed={PLAY_SEEDS[emb]}"], repo, root),
                           check=dataset_check(root, without=("action",))))
        s.append(Stage("merge_play", "merge robot + hand play", self.merged_play[1],
                       merge_command(self.merged_play, list(self.play.values())),
                       check=dataset_check(self.merged_play[1], without=("action",)),
                       deps=tuple(f"record_play_{e}" for e in self.play),
                       before=lambda: same_robot_type([r for _, r in self.play.values()], "claw_tabletop_play")))
        for task, (repo, root) in self.videos_with_actions.items():
            s.append(Stage(f"record_videos_{task}", f"record {p.task_videos} expert videos of {task} ({p.layout}, seeds "
                           f"from {VIDEO_SEED})", root,
                           self._record([f"--task={task}", f"--episodes={p.task_videos}", f"--layout={p.layout}",
                                         f"--seed={VIDEO_SEED}"], repo, root),
                           check=dataset_check(root, needs=("action",))))
        deps = tuple(f"record_videos_{t}" for t in self.tasks)
        if len(self.tasks) > 1:
            s.append(Stage("merge_videos", "merge the task videos (with their actions: the Oracle's data)",
                           self.videos_merged[1], merge_command(self.videos_merged, list(self.videos_with_actions.values())),
                           check=dataset_check(self.videos_merged[1], needs=("action",)), deps=deps))
            deps = ("merge_videos",)
        s.append(Stage("strip_videos", "the action-free task videos: remove action and observation.state", self.videos[1],
                       [cli("lerobot-edit-dataset"), f"--repo_id={self.videos_merged[0]}",
                        f"--root={self.videos_merged[1]}", f"--new_repo_id={self.videos[0]}",
                        f"--new_root={self.videos[1]}", "--operation.type=remove_feature",
                        "--operation.feature_names=[action,observation.state]"],
                       check=dataset_check(self.videos[1], without=("action", "observation.state")), deps=deps))
        for (task, k), (repo, root) in self.demos.items():
            s.append(Stage(f"record_demos_{task}_k{k}", f"record {k} labelled teleop demos ({task}, {p.layout}, seeds "
                           f"from {DEMO_SEED})", root,
                           self._record([f"--task={task}", f"--episodes={k}", f"--layout={p.layout}",
                                         f"--seed={DEMO_SEED}"], repo, root),
                           check=dataset_check(root, needs=("action",))))
        s.append(Stage("check_seeds", "check that play, task videos, demos and evaluation share no seed", self.seeds_file,
                       func=self._write_seeds,
                       deps=("merge_play", "strip_videos", *(f"record_demos_{t}_k{k}" for t, k in self.demos))))
        return s

    def _lam_stages(self) -> list[Stage]:
        p, s = self.p, []
        for (row, seed), run in self.lams.items():
            extra = [f"--policy.adversarial_steps={p.claw_steps}"] if row == "claw" else []  # δ at its cap at the end
            s.append(Stage(f"lam_{row}_s{seed}", f"train the {row} LAM on the play ({p.claw_steps} steps, seed {seed})",
                           run, self._train(run, self.merged_play, p.claw_steps, p.claw_batch_size, seed,
                                            ["--policy.type=claw", *lam_args(p.claw_args, row), *LAM_ROWS[row], *extra],
                                            workers=p.claw_num_workers),
                           check=ckpt_check(run), deps=("merge_play",)))
        for (row, seed), (repo, root) in self.latents.items():
            lam = _lam_of(row)
            src, dep = (self.merged_play, "merge_play") if row == "claw_play" else (self.videos, "strip_videos")
            what = "the play" if row == "claw_play" else "the action-free task videos"
            s.append(Stage(f"relabel_{row}_s{seed}", f"claw-relabel {what} with the {lam} LAM (seed {seed})", root,
                           [cli("claw-relabel"), f"--dataset.repo_id={src[0]}", f"--dataset.root={src[1]}",
                            f"--policy.path={self.lams[(lam, seed)] / CKPT}", f"--output_repo_id={repo}",
                            f"--output_root={root}", f"--device={'cpu' if p.device == 'cpu' else 'auto'}",
                            "--num_workers=0"],
                           check=dataset_check(root, needs=("action",)), deps=(f"lam_{lam}_s{seed}", dep)))
        return s

    def _pretrain_stages(self) -> list[Stage]:
        p, s = self.p, []
        for (row, seed), run in self.pretrains.items():
            if row == "oracle":
                policy = [*self._act("pretrain"), "--policy.pretrain_targets=actions", "--policy.use_state=false"]
                data, deps, what = self.videos_merged, ("check_seeds",), "the task videos' true actions"
            else:
                policy, data = self._act("pretrain"), self.latents[(row, seed)]
                if _lam_of(row) in NON_UNIT_LATENTS:  # regressed as vectors, MEAN_STD-normalised
                    policy.append("--policy.pretrain_targets=actions")
                deps, what = (f"relabel_{row}_s{seed}",), f"the {_lam_of(row)} latents of " + (
                    "the play" if row == "claw_play" else "the task videos")
            s.append(Stage(f"pretrain_{row}_s{seed}", f"pretrain ACT on {what} ({p.pretrain_steps} steps, seed {seed})",
                           run, self._train(run, data, p.pretrain_steps, p.act_batch_size, seed, policy),
                           check=ckpt_check(run), deps=deps))
        return s

    def _finetune_and_eval_stages(self) -> list[Stage]:
        p, s = self.p, []
        for key in self.trials:
            row, task, k, seed = key
            name = "{}_{}_k{}_s{}".format(*key)
            run, demos = self.finetunes[key], self.demos[(task, k)]
            if row == "scratch":
                policy, deps, what = self._act("scratch"), (), "train Scratch ACT"
            else:
                base = _pretrain_of(row)
                policy = [f"--policy.path={self.pretrains[(base, seed)] / CKPT}", "--policy.stage=finetune"]
                if base == "oracle":  # pretrained without the state: give the rows' use_state back
                    policy.append(f"--policy.use_state={self._use_state()}")
                if row.endswith("_unfrozen"):
                    policy.append("--policy.freeze_backbone=false")
                deps, what = (f"pretrain_{base}_s{seed}",), f"fine-tune {row}"
            s.append(Stage(f"finetune_{name}", f"{what} on {k} {task} demos ({p.finetune_steps} steps, seed {seed})", run,
                           self._train(run, demos, p.finetune_steps, p.act_batch_size, seed, policy),
                           check=ckpt_check(run), deps=(*deps, "check_seeds")))
            out = self.evals[key]
            s.append(Stage(f"eval_{name}", f"lerobot-eval {row} ({k} demos, seed {seed}) on {task} "
                           f"({self.eval_episodes(row)} trials from seed {EVAL_SEED})", out, self._eval(key),
                           check=lambda out=out: read_trials(out / "eval_info.json"), deps=(f"finetune_{name}",)))
        return s

    def _write_seeds(self) -> None:
        """Every kept episode's seed, by kind, from the recorders' own records; refuses any overlap and
        task videos that still hold an action."""
        kinds: dict[str, list[int]] = {f"play ({emb})": _recorded_seeds(root) for emb, (_, root) in self.play.items()}
        kinds["task videos"] = sorted(s for _, root in self.videos_with_actions.values() for s in _recorded_seeds(root))
        kinds["labelled demos"] = sorted({s for _, root in self.demos.values() for s in _recorded_seeds(root)})
        n = max(self.p.eval_episodes, self.p.baseline_eval_episodes)
        kinds["evaluation"] = list(range(EVAL_SEED, EVAL_SEED + n))
        clash = {f"{a} / {b}": sorted(set(kinds[a]) & set(kinds[b])) for i, a in enumerate(kinds)
                 for b in list(kinds)[i + 1:] if set(kinds[a]) & set(kinds[b])}
        if clash:
            raise ValueError(f"episodes of different kinds share seeds: {clash}")
        features = json.loads((self.videos[1] / "meta" / "info.json").read_text())["features"]
        if "action" in features or "observation.state" in features:
            raise ValueError(f"the action-free task videos at {self.videos[1]} still hold action / observation.state")
        self.seeds_file.write_text(json.dumps({k: _ranges(v) for k, v in kinds.items()}, indent=2))

    def paths(self) -> dict[str, str]:
        out = {f"play ({e})": str(r) for e, (_, r) in self.play.items()}
        out["action-free task videos"] = str(self.videos[1])
        out["task videos with actions (Oracle)"] = str(self.videos_merged[1])
        out.update({f"demos ({t}, K={k})": str(r) for (t, k), (_, r) in self.demos.items()})
        out.update({f"{row} LAM (seed {s})": str(run / CKPT) for (row, s), run in self.lams.items()})
        out.update({f"{row} pretrained ACT (seed {s})": str(run / CKPT) for (row, s), run in self.pretrains.items()})
        out["logs"] = str(self.root / "logs")
        return out

    def settings(self) -> dict:
        """What the run file pins: another size into the same folder is refused."""
        p = self.p
        # The tasks too: their videos are one pretraining set, so another --envs is another experiment.
        return {"table": 3, "preset": p.name, "tasks": self.tasks, "play_episodes": p.play_episodes, "play_steps": p.play_steps,
                "task_videos": p.task_videos, "demo_counts": list(p.demo_counts), "layout": p.layout,
                "claw_steps": p.claw_steps, "claw_batch_size": p.claw_batch_size, "claw_args": list(p.claw_args),
                "pretrain_steps": p.pretrain_steps, "finetune_steps": p.finetune_steps,
                "act_args": list(p.act_args), "eval_episodes": p.eval_episodes,
                "baseline_eval_episodes": p.baseline_eval_episodes, "eval_episode_length": p.eval_episode_length}

    def report(self, results, total_wall_s: float) -> dict:
        return build_table3(
            preset=self.p.name, tasks=self.tasks, k=self.p.k, demo_counts=list(self.p.demo_counts),
            evals={key: out / "eval_info.json" for key, out in self.evals.items()},
            seeds=json.loads(self.seeds_file.read_text()), protocol=self.protocol(), root=self.root,
            stages=[{"name": r.name, "title": r.title, "status": r.status, "wall_s": r.wall_s} for r in results],
            paths=self.paths(), total_wall_s=total_wall_s)

    render = staticmethod(render_table3)

    def protocol(self) -> dict[str, str]:
        p = self.p
        return {
            "lam": f"lerobot-train --policy.type=claw {' '.join(p.claw_args)}, {p.claw_steps} steps, batch "
                   f"{p.claw_batch_size}, on {p.play_episodes} + {p.play_episodes} action-free play episodes "
                   f"(arm, hand; {p.play_steps} frames each); row flags: "
                   + "; ".join(f"{r} {' '.join(f)}" for r, f in LAM_ROWS.items())
                   + " (LAPA and AdaWorld without --policy.lam_shift*, an option of CLAW's objective only)",
            "task_videos": f"{p.task_videos} scripted-teleop episodes per task, {p.layout} layouts, seeds from "
                           f"{VIDEO_SEED}, action and observation.state removed; claw-relabel writes each LAM's latents",
            "pretrain": f"claw_act --policy.stage=pretrain {' '.join(p.act_args)}, {p.pretrain_steps} steps, batch "
                        f"{p.act_batch_size}; Oracle: --policy.pretrain_targets=actions --policy.use_state=false on the "
                        "same videos' true actions; LAPA and AdaWorld latents (not unit-norm) with --policy.pretrain_targets=actions "
                        "(a plain MEAN_STD regression head); claw_play: CLAW's latents of the play",
            "finetune": f"--policy.stage=finetune (encoder frozen) on K labelled demos per task (seeds from {DEMO_SEED}), "
                        f"{p.finetune_steps} steps; Scratch: --policy.stage=scratch, the same ACT and steps"
                        + ("; *_unfrozen: --policy.freeze_backbone=false (ACT's backbone learning rate)" if p.unfrozen
                           else ""),
            "evaluation": f"lerobot-eval --env.layout={p.layout} --seed={EVAL_SEED}: trial i of every row on seed "
                          f"{EVAL_SEED} + i; {p.eval_episodes} trials per task and seed for {', '.join(PRIMARY_ROWS)}, "
                          f"{p.baseline_eval_episodes} for the other rows",
            "seeds": f"primary rows {list(p.seeds)}, other rows {list(p.baseline_seeds)}, curve {list(p.curve_seeds)}",
            "device": p.device,
        }


def lam_args(claw_args: tuple[str, ...], row: str) -> list[str]:
    """The preset's CLAW flags for one LAM row: the LAM-view shift is CLAW's own recipe option (the
    config refuses it for the LAPO and AdaWorld objectives), so the baselines train without it."""
    if row in ("claw", "claw_no_adv"):
        return list(claw_args)
    return [a for a in claw_args if not a.startswith(("--policy.lam_shift=", "--policy.lam_shift_start_step="))]


def _lam_of(row: str) -> str:
    """The LAM a row's latents come from (`claw_play`: CLAW's)."""
    base = _pretrain_of(row)
    return "claw" if base == "claw_play" else base


def _pretrain_of(row: str) -> str:
    """The pretrained ACT a row fine-tunes (`claw_unfrozen` fine-tunes CLAW's)."""
    return row.removesuffix("_unfrozen")


def _recorded_seeds(root: Path) -> list[int]:
    marker = Path(root) / "meta" / "claw_sim_record.json"
    if not marker.is_file():
        raise FileNotFoundError(f"{marker} is missing: {root} was not written by claw-sim-record")
    return [int(ep["seed"]) for ep in json.loads(marker.read_text())["episodes"]]


def _ranges(seeds: list[int]) -> list[list[int]]:
    """Sorted seeds as [first, last] runs (a readable seeds.json)."""
    out: list[list[int]] = []
    for s in sorted(set(seeds)):
        if out and s == out[-1][1] + 1:
            out[-1][1] = s
        else:
            out.append([s, s])
    return out


Pipeline = Table3Pipeline
