"""Table 2 of `claw-paper-eval` (visual planning): MPC-CEM success rates of LAPO, AdaWorld and CLAW.

Per env (Crafter, Jumper, Climber, Ninja): `claw-record-env` writes the image-only training video
(seeds from 0, as Table 7) and a lookup set with the true actions (seeds from 100,000);
`lerobot-train --policy.type=claw` trains LAPO (`--policy.objective=lapo`), AdaWorld (stage 1
`--policy.objective=adaworld`, then stage 2 on its frozen LAM, `--policy.lam_path`) and CLAW with
Table 7's recipe and sizes; `claw-plan` plans with each checkpoint on the same problems (seeds from
500,000), in each model's own latent space, and the CLAW run's random-plan baseline is the Random row.
"""

from __future__ import annotations

from pathlib import Path

from claw_pipeline.common.checks import CKPT, ckpt_check, dataset_check, json_check
from claw_pipeline.common.reports import dataset_summary
from claw_pipeline.common.stages import Stage, cli
from claw_pipeline.paper_eval.shared import (
    UsageError,
    lam_run_flags,
    load_preset,
    record_command,
    refuse_flags,
    require_positive,
    select_envs,
    train_options,
)
from claw_pipeline.paper_eval.table2.presets import (
    LOOKUP_SEED,
    PLAN_SEED,
    TABLE2_ENVS,
    TABLE2_ROWS,
    TRAIN_SEED,
    Table2Preset,
    get_table2_preset,
)
from claw_pipeline.paper_eval.table2.report import build_table2, read_plan_summary, render_table2

TITLE = "visual planning with MPC-CEM (Crafter, Procgen Jumper / Climber / Ninja)"
NOT_FLAGS = ("eval_episodes", "num_samples", "baseline_seeds")  # Table 7's flags that Table 2 has no use for


def resolve(cfg) -> Table2Preset:
    """The preset with the command line's overrides, checked (`cfg` is a PaperEvalConfig)."""
    p = load_preset(get_table2_preset, cfg.preset)
    select_envs(cfg.envs, TABLE2_ENVS)
    refuse_flags(cfg, NOT_FLAGS, 2)
    seeds = list(cfg.seeds) if cfg.seeds else None
    if seeds is not None and len(seeds) != 1:
        raise UsageError(f"--seeds={seeds}: Table 2 trains each row once; give one lerobot-train seed")
    p = p.with_overrides(train_episodes=cfg.train_episodes, crafter_train_episodes=cfg.crafter_train_episodes,
                         claw_steps=cfg.claw_steps, batch_size=cfg.batch_size, device=cfg.device, jobs=cfg.jobs,
                         seed=seeds[0] if seeds else None, problems=getattr(cfg, "problems", None),
                         lookup_episodes=getattr(cfg, "lookup_episodes", None))
    require_positive(p, ("train_episodes", "crafter_train_episodes", "lookup_episodes", "claw_steps", "batch_size",
                         "problems", "jobs"))
    return p


class Table2Pipeline:
    """The stage list of one Table 2 run; every path of the run is an attribute here."""

    def __init__(self, cfg):
        self.cfg, self.p = cfg, resolve(cfg)
        self.envs = [e for e in TABLE2_ENVS if e in (cfg.envs or TABLE2_ENVS)]  # the paper's column order
        self.root = Path(cfg.output_dir).resolve()
        d = self.root / "datasets"
        self.train_data = {e: (f"local/t2_{e}_train", d / f"{e}_train") for e in self.envs}
        self.lookup_data = {e: (f"local/t2_{e}_lookup", d / f"{e}_lookup") for e in self.envs}
        runs = ("lapo", "adaworld_s1", "adaworld", "claw")
        self.runs = {r: {e: self.root / "train" / f"{r}_{e}" for e in self.envs} for r in runs}
        self.plans = {r: {e: self.root / "plans" / f"{r}_{e}" for e in self.envs} for r in TABLE2_ROWS}

    def _record(self, env: str, mode: str, repo: str, root: Path, episodes: int, seed: int) -> list[str]:
        return record_command(env, mode, repo, root, episodes, seed,
                              *([f"--max_steps={self.p.max_steps}"] if self.p.max_steps else []))

    def _train(self, run: str, env: str) -> list[str]:
        out, (repo, root), p = self.runs[run][env], self.train_data[env], self.p
        flags = lam_run_flags(run, TABLE2_ROWS, self.runs["adaworld_s1"][env] / CKPT)
        if run == "claw":
            flags.append(f"--policy.adversarial_steps={p.claw_steps}")  # δ reaches its cap at the end (Table 7)
        return [cli("lerobot-train"), "--policy.type=claw", *p.claw_args, *flags,
                f"--dataset.repo_id={repo}", f"--dataset.root={root}",
                *train_options(out, p.claw_steps, p.batch_size, p.seed, p.device)]

    def _plan(self, row: str, env: str) -> list[str]:
        repo, root = self.lookup_data[env]
        return [cli("claw-plan"), f"--policy.path={self.runs[row][env] / CKPT}", f"--env={env}",
                f"--problems={self.p.problems}", f"--output_dir={self.plans[row][env]}", f"--seed={PLAN_SEED}",
                f"--lookup_dataset.repo_id={repo}", f"--lookup_dataset.root={root}", *self.p.plan_args,
                f"--policy.device={self.p.device}", f"--random_baseline={'true' if row == 'claw' else 'false'}",
                f"--viz_problem={0 if row == 'claw' else -1}"]

    def stages(self) -> list[Stage]:
        p, s = self.p, []
        for e in self.envs:
            n = p.crafter_train_episodes if e == "crafter" else p.train_episodes
            repo, root = self.train_data[e]
            s.append(Stage(f"record_train_{e}", f"record {n} training episodes ({e}, seeds from {TRAIN_SEED})", root,
                           self._record(e, "train", repo, root, n, TRAIN_SEED), check=dataset_check(root)))
            repo, root = self.lookup_data[e]
            s.append(Stage(f"record_lookup_{e}", f"record {p.lookup_episodes} lookup episodes with actions ({e}, "
                           f"seeds from {LOOKUP_SEED})", root,
                           self._record(e, "lookup", repo, root, p.lookup_episodes, LOOKUP_SEED), check=dataset_check(root)))
        for e in self.envs:
            for run, deps in (("lapo", ()), ("adaworld_s1", ()), ("adaworld", (f"train_adaworld_s1_{e}",)), ("claw", ())):
                out = self.runs[run][e]
                s.append(Stage(f"train_{run}_{e}", f"train {run} on {e} ({p.claw_steps} steps, seed {p.seed})", out,
                               self._train(run, e), check=ckpt_check(out), deps=(f"record_train_{e}", *deps)))
            for row in TABLE2_ROWS:
                out = self.plans[row][e]
                s.append(Stage(f"plan_{row}_{e}", f"claw-plan {row} on {e} ({p.problems} problems)", out,
                               self._plan(row, e), check=json_check(out / "summary.json", read_plan_summary),
                               deps=(f"train_{row}_{e}", f"record_lookup_{e}")))
        return s

    def paths(self) -> dict[str, str]:
        out = {f"training video ({e})": str(self.train_data[e][1]) for e in self.envs}
        out.update({f"lookup set ({e})": str(self.lookup_data[e][1]) for e in self.envs})
        for run, per_env in self.runs.items():
            out.update({f"{run} checkpoint ({e})": str(path / CKPT) for e, path in per_env.items()})
        for row, per_env in self.plans.items():
            out.update({f"{row} plans ({e})": str(path) for e, path in per_env.items()})
        out["logs"] = str(self.root / "logs")
        return out

    def settings(self) -> dict:
        """What the run file pins: another size into the same folder is refused."""
        p = self.p
        return {"table": 2, "preset": p.name, "train_episodes": p.train_episodes,
                "crafter_train_episodes": p.crafter_train_episodes, "lookup_episodes": p.lookup_episodes,
                "max_steps": p.max_steps, "claw_steps": p.claw_steps, "claw_args": list(p.claw_args),
                "batch_size": p.batch_size, "seed": p.seed, "problems": p.problems, "plan_args": list(p.plan_args)}

    def report(self, results, total_wall_s: float) -> dict:
        data = {e: {"train": dataset_summary(self.train_data[e][1]), "lookup": dataset_summary(self.lookup_data[e][1])}
                for e in self.envs}
        summaries = {row: {e: self.plans[row][e] / "summary.json" for e in self.envs} for row in TABLE2_ROWS}
        return build_table2(
            preset=self.p.name, envs=self.envs, summaries=summaries, data=data, protocol=self.protocol(),
            stages=[{"name": r.name, "title": r.title, "status": r.status, "wall_s": r.wall_s} for r in results],
            paths=self.paths(), total_wall_s=total_wall_s)

    render = staticmethod(render_table2)

    def protocol(self) -> dict[str, str]:
        p = self.p
        return {
            "train_seed": f"{TRAIN_SEED} (training episode i from seed {TRAIN_SEED} + i)",
            "lookup_seed": f"{LOOKUP_SEED} (lookup episode i, with the true actions, from seed {LOOKUP_SEED} + i)",
            "plan_seed": f"{PLAN_SEED} (problem k from seed {PLAN_SEED} + k: 15 random actions from a fresh start, "
                         "the frame at t = 15 the goal)",
            "training": f"lerobot-train --policy.type=claw {' '.join(p.claw_args)}, {p.claw_steps} steps, batch "
                        f"{p.batch_size}, seed {p.seed}; rows: LAPO --policy.objective=lapo, AdaWorld "
                        "--policy.objective=adaworld (stage 1, then stage 2 with --policy.lam_path), CLAW "
                        "--policy.objective=claw --policy.adversarial=true",
            "planning": f"claw-plan --problems={p.problems} {' '.join(p.plan_args)} (other CEM flags: claw-plan's "
                        "defaults, the paper's 64 × horizon 5 × 5 iterations, 32 elites, execute 5, ≤ 20 MPC "
                        "iterations); CEM in each model's latent space (CLAW unit sphere, AdaWorld N(0, I) prior, "
                        "LAPO codebook); latents → actions by nearest neighbour in the lookup set",
            "success": "real frame's pixel MSE to the goal (64², [0, 1]) < 0.001 after an executed chunk "
                       "(claw-plan's --success_mse)",
            "random": "claw-plan's random-plan baseline in the CLAW run: uniform random actions, the same budget",
            "device": p.device,
        }


Pipeline = Table2Pipeline
