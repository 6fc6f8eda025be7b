"""Table 7 of `claw-paper-eval` (controllability): PSNR and ΔPSNR on Crafter and Procgen.

Per env, `claw-record-env` writes the image-only training video (seeds from 0) and held-out video
(seeds from 900,000); `lerobot-train --policy.type=claw` trains CLAW and CLAW No-Adv
(`--policy.adversarial=false`) once per seed, and the baselines that have a world model once per
baseline seed: LAPO (`--policy.objective=lapo`, deterministic FDM) and AdaWorld (stage 1, the β-VAE
LAM with a deterministic decoder, then stage 2, a diffusion world model on the frozen LAM through
`--policy.lam_path`, as Table 2); `claw-diagnose` measures PSNR and ΔPSNR of each checkpoint on the
held-out video (random latents from each model's own latent space).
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
    require_positive,
    select_envs,
    train_options,
)
from claw_pipeline.paper_eval.table7.presets import (
    EVAL_SEED,
    TABLE7_BASELINE_ROWS,
    TABLE7_ENVS,
    TABLE7_ROWS,
    TRAIN_SEED,
    Table7Preset,
    get_table7_preset,
)
from claw_pipeline.paper_eval.table7.report import build_table7, read_diagnostics, render_table7

TITLE = "controllability: PSNR and ΔPSNR (Crafter, Procgen Climber / Jumper / Ninja)"


def resolve(cfg) -> Table7Preset:
    """The preset with the command line's overrides, checked (`cfg` is a PaperEvalConfig)."""
    p = load_preset(get_table7_preset, cfg.preset)
    select_envs(cfg.envs, TABLE7_ENVS)
    p = p.with_overrides(train_episodes=cfg.train_episodes, crafter_train_episodes=cfg.crafter_train_episodes,
                         eval_episodes=cfg.eval_episodes, claw_steps=cfg.claw_steps, batch_size=cfg.batch_size,
                         num_samples=cfg.num_samples, device=cfg.device, jobs=cfg.jobs,
                         seeds=tuple(cfg.seeds) if cfg.seeds else None,
                         baseline_seeds=tuple(cfg.baseline_seeds) if cfg.baseline_seeds else None)
    require_positive(p, ("train_episodes", "crafter_train_episodes", "eval_episodes", "claw_steps", "batch_size",
                         "num_samples", "jobs"))
    for flag, seeds in (("seeds", p.seeds), ("baseline_seeds", p.baseline_seeds)):
        if len(set(seeds)) != len(seeds):
            raise UsageError(f"--{flag}={list(seeds)} repeats a seed")
    return p


def row_seeds(p: Table7Preset, row: str) -> tuple[int, ...]:
    """The lerobot-train seeds of one Table 7 row."""
    return p.baseline_seeds if row in TABLE7_BASELINE_ROWS else p.seeds


class Table7Pipeline:
    """The stage list of one Table 7 run; every path of the run is an attribute here."""

    def __init__(self, cfg):
        self.cfg, self.p = cfg, resolve(cfg)
        self.envs = [e for e in TABLE7_ENVS if e in (cfg.envs or TABLE7_ENVS)]  # the paper's column order
        self.root = Path(cfg.output_dir).resolve()
        d = self.root / "datasets"
        self.train_data = {e: (f"local/t7_{e}_train", d / f"{e}_train") for e in self.envs}
        self.eval_data = {e: (f"local/t7_{e}_heldout", d / f"{e}_heldout") for e in self.envs}
        # Training runs: the rows, plus AdaWorld's stage 1 (the LAM its stage-2 world model is trained on).
        runs = {**{row: row_seeds(self.p, row) for row in TABLE7_ROWS}, "adaworld_s1": row_seeds(self.p, "adaworld")}
        self.runs = {run: {e: {s: self.root / "train" / f"{run}_{e}_s{s}" for s in seeds} for e in self.envs}
                     for run, seeds in runs.items()}
        self.diagnostics = {row: {e: {s: self.root / "diagnostics" / f"{row}_{e}_s{s}.json" for s in row_seeds(self.p, row)}
                                  for e in self.envs} for row in TABLE7_ROWS}

    def _record(self, env: str, repo: str, root: Path, episodes: int, seed: int) -> list[str]:
        return record_command(env, "train", repo, root, episodes, seed,
                              *([f"--max_steps={self.p.max_steps}"] if self.p.max_steps else []))

    def _train(self, run: str, env: str, seed: int) -> list[str]:
        out, (repo, root), steps = self.runs[run][env][seed], self.train_data[env], self.p.claw_steps
        stage1 = self.runs["adaworld_s1"][env].get(seed)  # AdaWorld's LAM, on the baseline seeds only
        flags = lam_run_flags(run, TABLE7_ROWS, stage1 / CKPT if stage1 else None)
        if run in ("claw", "claw_no_adv"):
            flags.append(f"--policy.adversarial_steps={steps}")  # δ reaches its cap at the end, as claw-demo
        return [cli("lerobot-train"), "--policy.type=claw", *self.p.claw_args, *flags,
                f"--dataset.repo_id={repo}", f"--dataset.root={root}",
                *train_options(out, steps, self.p.batch_size, seed, self.p.device)]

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
                           self._record(e, repo, root, n, TRAIN_SEED), check=dataset_check(root)))
            repo, root = self.eval_data[e]
            s.append(Stage(f"record_heldout_{e}", f"record {p.eval_episodes} held-out episodes ({e}, seeds from {EVAL_SEED})",
                           root, self._record(e, repo, root, p.eval_episodes, EVAL_SEED), check=dataset_check(root)))
        for e in self.envs:
            for row in TABLE7_ROWS:
                for seed in row_seeds(p, row):
                    deps = (f"record_train_{e}",)
                    if row == "adaworld":  # stage 1 first: stage 2's world model trains on its frozen LAM
                        run = self.runs["adaworld_s1"][e][seed]
                        s.append(Stage(f"train_adaworld_s1_{e}_s{seed}", f"train adaworld_s1 (the LAM) on {e} "
                                       f"({p.claw_steps} steps, seed {seed})", run, self._train("adaworld_s1", e, seed),
                                       check=ckpt_check(run), deps=deps))
                        deps = (*deps, f"train_adaworld_s1_{e}_s{seed}")
                    run = self.runs[row][e][seed]
                    s.append(Stage(f"train_{row}_{e}_s{seed}", f"train {row} on {e} ({p.claw_steps} steps, seed {seed})",
                                   run, self._train(row, e, seed), check=ckpt_check(run), deps=deps))
                    out = self.diagnostics[row][e][seed]
                    s.append(Stage(f"diagnose_{row}_{e}_s{seed}", f"claw-diagnose {row} on held-out {e} (seed {seed})",
                                   out, self._diagnose(row, e, seed), check=json_check(out, read_diagnostics),
                                   deps=(f"train_{row}_{e}_s{seed}", f"record_heldout_{e}")))
        return s

    def paths(self) -> dict[str, str]:
        out = {f"training video ({e})": str(self.train_data[e][1]) for e in self.envs}
        out.update({f"held-out video ({e})": str(self.eval_data[e][1]) for e in self.envs})
        for row, per_env in self.runs.items():  # adaworld_s1: AdaWorld's stage-1 LAM
            for e, per_seed in per_env.items():
                for seed, run in per_seed.items():
                    out[f"{row} checkpoint ({e}, seed {seed})"] = str(run / CKPT)
        out["logs"] = str(self.root / "logs")
        return out

    def settings(self) -> dict:
        """What the run file pins: another size into the same folder is refused."""
        p = self.p
        return {"table": 7, "preset": p.name, "train_episodes": p.train_episodes,
                "crafter_train_episodes": p.crafter_train_episodes, "eval_episodes": p.eval_episodes,
                "max_steps": p.max_steps, "claw_steps": p.claw_steps, "claw_args": list(p.claw_args),
                "batch_size": p.batch_size, "num_samples": p.num_samples,
                "baseline_seeds": list(p.baseline_seeds)}

    def report(self, results, total_wall_s: float) -> dict:
        data = {e: {"train": dataset_summary(self.train_data[e][1]), "eval": dataset_summary(self.eval_data[e][1])}
                for e in self.envs}
        return build_table7(
            preset=self.p.name, envs=self.envs, seeds=list(self.p.seeds), baseline_seeds=list(self.p.baseline_seeds),
            diagnostics=self.diagnostics, data=data,
            protocol=self.protocol(),
            stages=[{"name": r.name, "title": r.title, "status": r.status, "wall_s": r.wall_s} for r in results],
            paths=self.paths(), total_wall_s=total_wall_s,
        )

    render = staticmethod(render_table7)

    def protocol(self) -> dict[str, str]:
        p = self.p
        return {
            "train_seed": f"{TRAIN_SEED} (episode i from seed {TRAIN_SEED} + i)",
            "eval_seed": f"{EVAL_SEED} (held-out episode i from seed {EVAL_SEED} + i: other levels / worlds)",
            "training": f"lerobot-train --policy.type=claw {' '.join(p.claw_args)}, {p.claw_steps} steps, batch "
                        f"{p.batch_size}, seeds {list(p.seeds)}; No-Adv adds --policy.adversarial=false; LAPO "
                        f"--policy.objective=lapo and AdaWorld --policy.objective=adaworld (stage 1, then stage 2 with "
                        f"--policy.lam_path), seeds {list(p.baseline_seeds)}",
            "measure": f"claw-diagnose --num_samples={p.num_samples} --seed=0: PSNR = psnr_rollout (o_i + latents the LAM "
                       "infers from the true clip), ΔPSNR = psnr_rollout − psnr_random (random latents from the model's own "
                       "space: unit directions for CLAW, codebook codes for LAPO, the N(0, I) prior for AdaWorld), at the "
                       "model resolution, on [0, 1] images",
            "device": p.device,
        }


Pipeline = Table7Pipeline
