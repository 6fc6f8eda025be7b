"""Table 1 of `claw-paper-eval`: latent action policy learning on Crafter and OGBench Scene (§4.3.1).

Per env, `claw-record-env` writes the LAM's image-only training video (seeds from 0) and the lookup
sets with true actions (seeds from 100,000: Crafter one set, OGBench one per task); per task the
BC expert video (seeds from 200,000; Crafter Greedy Wood reuses the LAM video, the expert's own
task). Per LAM row (LAPO, AdaWorld, CLAW) and seed: `lerobot-train --policy.type=claw` trains the
LAM, `claw-relabel` writes its latents into each task's expert video, `lerobot-train
--policy.type=claw_latent_bc` trains π(z | o) on them, and `claw-lookup-eval` plays the task from
seeds 500,000+ through that LAM's lookup table. The Random row plays random actions.
"""

from __future__ import annotations

from pathlib import Path

from claw_pipeline.common.checks import CKPT, ckpt_check, dataset_check, json_check
from claw_pipeline.common.reports import dataset_summary
from claw_pipeline.common.stages import Stage, cli
from claw_pipeline.paper_eval.shared import (
    UsageError,
    load_preset,
    record_command,
    refuse_flags,
    require_positive,
    train_options,
)
from claw_pipeline.paper_eval.table1.presets import (
    EVAL_SEED,
    EXPERT_SEED,
    LAM_SEED,
    LOOKUP_SEED,
    TABLE1_LAM_ROWS,
    TABLE1_TASKS,
    Table1Preset,
    get_table1_preset,
)
from claw_pipeline.paper_eval.table1.report import build_table1, read_lookup_summary, render_table1
from claw_sim.benchmarks.lookup_tasks import ENVS, TASKS

TITLE = "latent BC + nearest-neighbour action lookup (Crafter, OGBench Scene)"


def select_tasks(names: list[str]) -> list[str]:
    """`--envs` for Table 1: tasks (greedy_wood, ...) or envs (crafter, ogbench_scene: all their tasks)."""
    if not names:
        return list(TABLE1_TASKS)
    bad = [n for n in names if n not in TASKS and n not in ENVS]
    if bad:
        raise UsageError(f"--envs={names}: Table 1 takes tasks {list(TASKS)} or envs {list(ENVS)}")
    wanted = {n for n in names if n in TASKS} | {t for n in names if n in ENVS for t, e in TASKS.items() if e == n}
    return [t for t in TABLE1_TASKS if t in wanted]


def lookup_key(task: str) -> str:
    """Crafter's two tasks share one lookup set (the paper's 20 trajectories); OGBench has one per task."""
    return "crafter" if TASKS[task] == "crafter" else task


def resolve(cfg) -> Table1Preset:
    p = load_preset(get_table1_preset, cfg.preset)
    refuse_flags(cfg, ("baseline_seeds",), 1, hint="; Table 1 trains every row on --seeds")
    p = p.with_overrides(train_episodes=cfg.train_episodes, crafter_train_episodes=cfg.crafter_train_episodes,
                         eval_episodes=cfg.eval_episodes, claw_steps=cfg.claw_steps, batch_size=cfg.batch_size,
                         bc_steps=getattr(cfg, "bc_steps", None), device=cfg.device, jobs=cfg.jobs,
                         seeds=tuple(cfg.seeds) if cfg.seeds else None)
    lookup = getattr(cfg, "lookup_episodes", None)  # one number for every lookup set
    if lookup is not None:
        p = p.with_overrides(lookup_episodes={env: lookup for env in p.lookup_episodes})
        if lookup < 1:
            raise UsageError(f"--lookup_episodes={lookup} must be at least 1")
    require_positive(p, ("train_episodes", "crafter_train_episodes", "eval_episodes", "claw_steps", "batch_size",
                         "bc_steps", "jobs"))
    if len(set(p.seeds)) != len(p.seeds):
        raise UsageError(f"--seeds={list(p.seeds)} repeats a seed")
    return p


class Table1Pipeline:
    """The stage list of one Table 1 run; every path of the run is an attribute here."""

    def __init__(self, cfg):
        self.cfg, self.p = cfg, resolve(cfg)
        self.tasks = select_tasks(list(cfg.envs))
        self.envs = [e for e in ENVS if any(TASKS[t] == e for t in self.tasks)]
        self.root = Path(cfg.output_dir).resolve()
        d = self.root / "datasets"
        self.lam_data = {e: (f"local/t1_{e}_lam", d / f"{e}_lam") for e in self.envs}
        self.expert_data = {t: self.lam_data["crafter"] if t == "greedy_wood" else (f"local/t1_{t}_expert", d / f"{t}_expert")
                            for t in self.tasks}
        self.lookup_sets = {t: (f"local/t1_{lookup_key(t)}_lookup", d / f"{lookup_key(t)}_lookup") for t in self.tasks}
        self.lams = {row: {e: {s: self.root / "train" / f"lam_{row}_{e}_s{s}" for s in self.p.seeds} for e in self.envs}
                     for row in TABLE1_LAM_ROWS}
        self.relabelled = {row: {t: {s: (f"local/t1_{row}_{t}_s{s}", d / f"latents_{row}_{t}_s{s}") for s in self.p.seeds}
                                 for t in self.tasks} for row in TABLE1_LAM_ROWS}
        self.bcs = {row: {t: {s: self.root / "train" / f"bc_{row}_{t}_s{s}" for s in self.p.seeds} for t in self.tasks}
                    for row in TABLE1_LAM_ROWS}
        self.evals = {row: {t: {s: self.root / "evals" / f"{row}_{t}_s{s}" for s in self.p.seeds} for t in self.tasks}
                      for row in TABLE1_LAM_ROWS}
        self.evals["random"] = {t: {0: self.root / "evals" / f"random_{t}"} for t in self.tasks}

    # -- commands -------------------------------------------------------------------------------------------
    def _record(self, env: str, task: str, mode: str, repo: str, root: Path, episodes: int, seed: int) -> list[str]:
        p = self.p
        return record_command(env, mode, repo, root, episodes, seed, f"--task={task}",
                              *([f"--max_steps={p.record_max_steps}"] if p.record_max_steps else []),
                              *([f"--render={p.render}"] if env == "ogbench_scene" else []))

    def _train_common(self, out: Path, steps: int, batch: int, seed: int) -> list[str]:
        return train_options(out, steps, batch, seed, self.p.device)

    def _train_lam(self, row: str, env: str, seed: int) -> list[str]:
        repo, root = self.lam_data[env]
        extra = (f"--policy.adversarial_steps={self.p.claw_steps}",) if row == "claw" else ()  # δ cap at the end
        return [cli("lerobot-train"), "--policy.type=claw", *self.p.claw_args, *TABLE1_LAM_ROWS[row], *extra,
                f"--dataset.repo_id={repo}", f"--dataset.root={root}",
                *self._train_common(self.lams[row][env][seed], self.p.claw_steps, self.p.batch_size, seed)]

    def _relabel(self, row: str, task: str, seed: int) -> list[str]:
        (repo, root), (out_repo, out_root) = self.expert_data[task], self.relabelled[row][task][seed]
        device = "cpu" if self.p.device == "cpu" else "auto"
        return [cli("claw-relabel"), f"--dataset.repo_id={repo}", f"--dataset.root={root}",
                f"--policy.path={self.lams[row][TASKS[task]][seed] / CKPT}", f"--output_repo_id={out_repo}",
                f"--output_root={out_root}", f"--device={device}", "--num_workers=0"]

    def _train_bc(self, row: str, task: str, seed: int) -> list[str]:
        repo, root = self.relabelled[row][task][seed]
        return [cli("lerobot-train"), "--policy.type=claw_latent_bc", *self.p.bc_args, f"--dataset.repo_id={repo}",
                f"--dataset.root={root}", *self._train_common(self.bcs[row][task][seed], self.p.bc_steps,
                                                              self.p.bc_batch_size, seed)]

    def _eval(self, row: str, task: str, seed: int) -> list[str]:
        p, env = self.p, TASKS[task]
        args = [cli("claw-lookup-eval"), f"--task={task}", f"--episodes={p.eval_episodes}", f"--seed={EVAL_SEED}",
                f"--max_steps={p.eval_max_steps[env]}", f"--render={p.render}", f"--output_dir={self.evals[row][task][seed]}",
                f"--device={'cpu' if p.device == 'cpu' else p.device}"]
        if row == "random":
            return [*args, "--random=true"]
        repo, root = self.lookup_sets[task]
        return [*args, f"--policy.path={self.bcs[row][task][seed] / CKPT}", f"--lam.path={self.lams[row][env][seed] / CKPT}",
                f"--lookup_dataset.repo_id={repo}", f"--lookup_dataset.root={root}"]

    # -- stages ---------------------------------------------------------------------------------------------
    def stages(self) -> list[Stage]:
        p, s = self.p, []
        lam_task = {"crafter": "greedy_wood", "ogbench_scene": "any"}
        for e in self.envs:
            n = p.crafter_train_episodes if e == "crafter" else p.train_episodes
            repo, root = self.lam_data[e]
            s.append(Stage(f"record_lam_{e}", f"record {n} LAM training episodes ({e}, seeds from {LAM_SEED})", root,
                           self._record(e, lam_task[e], "train", repo, root, n, LAM_SEED), check=dataset_check(root)))
        for t in self.tasks:
            if t != "greedy_wood":
                repo, root = self.expert_data[t]
                n = p.expert_episodes[t]
                s.append(Stage(f"record_expert_{t}", f"record {n} expert episodes ({t}, seeds from {EXPERT_SEED})", root,
                               self._record(TASKS[t], t, "train", repo, root, n, EXPERT_SEED), check=dataset_check(root)))
        first_task: dict[str, str] = {}
        for t in self.tasks:
            first_task.setdefault(lookup_key(t), t)
        for key, t in first_task.items():
            env = TASKS[t]
            played = "greedy_wood" if env == "crafter" else t  # Crafter's set: the expert's long play, for both tasks
            repo, root = self.lookup_sets[t]
            n = p.lookup_episodes[env]
            s.append(Stage(f"record_lookup_{key}", f"record the {key} lookup set ({n} episodes with actions, seeds from "
                           f"{LOOKUP_SEED})", root, self._record(env, played, "lookup", repo, root, n, LOOKUP_SEED),
                           check=dataset_check(root)))
        for t in self.tasks:
            out = self.evals["random"][t][0] / "summary.json"
            s.append(Stage(f"eval_random_{t}", f"Random on {t} ({p.eval_episodes} episodes)", out,
                           self._eval("random", t, 0), check=json_check(out, lambda x: read_lookup_summary(x, p.eval_episodes))))
        for row in TABLE1_LAM_ROWS:
            for seed in p.seeds:
                for e in self.envs:
                    run = self.lams[row][e][seed]
                    s.append(Stage(f"train_lam_{row}_{e}_s{seed}", f"train the {row} LAM on {e} ({p.claw_steps} steps, "
                                   f"seed {seed})", run, self._train_lam(row, e, seed), check=ckpt_check(run),
                                   deps=(f"record_lam_{e}",)))
                for t in self.tasks:
                    e = TASKS[t]
                    expert = "record_lam_crafter" if t == "greedy_wood" else f"record_expert_{t}"
                    repo, root = self.relabelled[row][t][seed]
                    s.append(Stage(f"relabel_{row}_{t}_s{seed}", f"claw-relabel the {t} expert video with the {row} LAM "
                                   f"(seed {seed})", root, self._relabel(row, t, seed), check=dataset_check(root),
                                   deps=(f"train_lam_{row}_{e}_s{seed}", expert)))
                    run = self.bcs[row][t][seed]
                    s.append(Stage(f"train_bc_{row}_{t}_s{seed}", f"train latent BC on {row} latents of {t} ({p.bc_steps} "
                                   f"steps, seed {seed})", run, self._train_bc(row, t, seed), check=ckpt_check(run),
                                   deps=(f"relabel_{row}_{t}_s{seed}",)))
                    out = self.evals[row][t][seed] / "summary.json"
                    lookup = f"record_lookup_{lookup_key(t)}"
                    s.append(Stage(f"eval_{row}_{t}_s{seed}", f"{row} latent BC + lookup on {t} ({p.eval_episodes} "
                                   f"episodes, seed {seed})", out, self._eval(row, t, seed),
                                   check=json_check(out, lambda x: read_lookup_summary(x, p.eval_episodes)),
                                   deps=(f"train_bc_{row}_{t}_s{seed}", lookup)))
        return s

    # -- run file and report --------------------------------------------------------------------------------
    def settings(self) -> dict:
        p = self.p
        return {"table": 1, "preset": p.name, "crafter_train_episodes": p.crafter_train_episodes,
                "train_episodes": p.train_episodes, "expert_episodes": dict(p.expert_episodes),
                "lookup_episodes": dict(p.lookup_episodes), "eval_episodes": p.eval_episodes,
                "record_max_steps": p.record_max_steps, "eval_max_steps": dict(p.eval_max_steps), "render": p.render,
                "claw_steps": p.claw_steps, "batch_size": p.batch_size, "claw_args": list(p.claw_args),
                "bc_steps": p.bc_steps, "bc_batch_size": p.bc_batch_size, "bc_args": list(p.bc_args)}

    def paths(self) -> dict[str, str]:
        out = {f"LAM training video ({e})": str(self.lam_data[e][1]) for e in self.envs}
        out.update({f"expert video ({t})": str(self.expert_data[t][1]) for t in self.tasks})
        out.update({f"lookup set ({t})": str(self.lookup_sets[t][1]) for t in self.tasks})
        out.update({f"{row} evaluation ({t}, seed {s})": str(d) for row, per in self.evals.items()
                    for t, per_seed in per.items() for s, d in per_seed.items()})
        out["logs"] = str(self.root / "logs")
        return out

    def report(self, results, total_wall_s: float) -> dict:
        data = {f"LAM video {e}": dataset_summary(self.lam_data[e][1]) for e in self.envs}
        data.update({f"expert video {t}": dataset_summary(self.expert_data[t][1]) for t in self.tasks if t != "greedy_wood"})
        data.update({f"lookup set {t}": dataset_summary(self.lookup_sets[t][1]) for t in self.tasks})
        summaries = {"random": {t: {0: self.evals["random"][t][0] / "summary.json"} for t in self.tasks}}
        summaries.update({row: {t: {s: self.evals[row][t][s] / "summary.json" for s in self.p.seeds} for t in self.tasks}
                          for row in TABLE1_LAM_ROWS})
        return build_table1(
            preset=self.p.name, tasks=self.tasks, seeds=list(self.p.seeds), summaries=summaries, data=data,
            protocol=self.protocol(), paths=self.paths(), total_wall_s=total_wall_s, episodes=self.p.eval_episodes,
            eval_seed=EVAL_SEED,
            stages=[{"name": r.name, "title": r.title, "status": r.status, "wall_s": r.wall_s} for r in results],
        )

    render = staticmethod(render_table1)

    def protocol(self) -> dict[str, str]:
        p = self.p
        return {
            "eval_seed": f"{EVAL_SEED} (evaluation episode i from seed {EVAL_SEED} + i, every row)",
            "data_seeds": f"LAM video from {LAM_SEED}, lookup sets from {LOOKUP_SEED}, BC expert video from {EXPERT_SEED}",
            "lam": f"lerobot-train --policy.type=claw {' '.join(p.claw_args)}, {p.claw_steps} steps, batch {p.batch_size}; "
                   + "; ".join(f"{r}: {' '.join(f)}" for r, f in TABLE1_LAM_ROWS.items()),
            "policy": f"lerobot-train --policy.type=claw_latent_bc {' '.join(p.bc_args)}, {p.bc_steps} steps, batch "
                      f"{p.bc_batch_size} (ResNet-18 + linear head, L1, Adam 1e-4), seeds {list(p.seeds)}",
            "lookup": "claw-lookup-eval: the lookup set's (o_i, o_i+1) pairs encoded by the row's LAM; the policy's latent "
                      "→ its nearest lookup latent → that pair's true action",
            "step caps": ", ".join(f"{e} {n}" for e, n in p.eval_max_steps.items()) + f"; OGBench render {p.render}",
            "device": p.device,
        }


Pipeline = Table1Pipeline
