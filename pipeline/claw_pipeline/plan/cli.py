"""`claw-plan`: visual planning with MPC-CEM through a CLAW world model (paper Table 2, supplement
"Visual planning"), with a random-action baseline on the same problems.

    claw-plan --policy.path=CKPT --env=procgen_ninja --problems=50 --output_dir=outputs/plan/ninja \\
        --lookup_dataset.repo_id=local/ninja_lookup --lookup_dataset.root=data/ninja_lookup \\
        --policy.sampler=dpmpp_2m --num_steps=9

Problem k is drawn from seed `--seed + k` (mpc.py); CEM searches the checkpoint's own latent
space (common/latent_spaces.py: unit-norm latents for CLAW, the N(0, I) prior for AdaWorld, LAPO's codebook
through its quantiser) with the paper's settings (64 candidates, horizon 5, 5 iterations, 32 elites, execute 5, <= 20 MPC
iterations, cost = pixel MSE of the imagined final frame to the goal); latents become actions by
nearest-neighbour lookup in `--lookup_dataset` encoded by the checkpoint's LAM.

Output (`--output_dir`): `run.json` (the settings; a rerun with different ones is refused),
`results.jsonl` (one line per finished problem, rewritten atomically: a kill loses at most the
problem in progress, a rerun skips the finished ones), `summary.json` (success rate ± SEM for claw
and random), and for problem `--viz_problem` `viz_problem.npz` + `plan.rrd` (claw-viz `plan` view).
"""

# No `from __future__ import annotations`: parser.wrap() reads the real annotation of the config argument.

import json
import logging
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from lerobot.configs import parser
from lerobot.configs.policies import PreTrainedConfig

from claw_pipeline.common.latent_spaces import SPACES, latent_space
from claw_pipeline.common.lookup import LookupDatasetConfig
from claw_pipeline.common.resume import load_results, write_atomic
from claw_pipeline.common.stats import success_summary
from claw_pipeline.plan import mpc

TOOL = "claw-plan"
# Settings that change results: a rerun into the same output_dir must match them.
RESULT_KEYS = ("env", "task", "layout", "seed", "problem_length", "num_samples", "horizon", "iterations",
               "num_elites", "execute", "max_iterations", "success_mse", "checkpoint", "sampler", "num_steps",
               "lookup")


@dataclass
class PlanConfig:
    # --policy.path=<claw checkpoint>; --policy.sampler / --policy.device override its config.
    policy: PreTrainedConfig | None = None
    env: str | None = None  # crafter | procgen_climber | procgen_jumper | procgen_ninja | claw_ur5
    problems: int = 10
    output_dir: Path | None = None
    lookup_dataset: LookupDatasetConfig = field(default_factory=LookupDatasetConfig)
    seed: int = 0  # problem k is drawn from seed + k
    task: str | None = None  # claw_ur5: the tabletop task (push_duck default)
    layout: str = "wide"  # claw_ur5: wide | table
    problem_length: int = 15  # random actions from the start to the goal
    num_samples: int = 64
    horizon: int = 5
    iterations: int = 5
    num_elites: int = 32
    execute: int = 5
    max_iterations: int = 20
    success_mse: float = 0.001  # success: real frame's pixel MSE (in [0, 1]) to the goal below this
    num_steps: int | None = None  # ODE steps per chunk; None = the checkpoint's num_sampling_steps
    random_baseline: bool = True
    viz_problem: int = 0  # the problem whose candidates and imagined rollouts are saved; -1: none
    viz_top_k: int = 4

    def __post_init__(self) -> None:
        import lerobot_policy_claw  # noqa: F401  (registers the claw type)

        self._policy_error = None
        policy_path = parser.get_path_arg("policy")
        if policy_path:
            cli_overrides = parser.get_cli_overrides("policy") or []
            try:
                self.policy = PreTrainedConfig.from_pretrained(policy_path, cli_overrides=cli_overrides)
            except Exception as err:  # noqa: BLE001  draccus would replace the message; validate() raises it
                self._policy_error = f"--policy.path={policy_path} is not a loadable checkpoint: {err}"
                return
            self.policy.pretrained_path = Path(policy_path) if Path(policy_path).exists() else policy_path

    @classmethod
    def __get_path_fields__(cls) -> list[str]:
        return ["policy"]

    def validate(self) -> None:
        from claw_sim.plan_envs import PLAN_ENVS

        if self.env not in PLAN_ENVS:
            raise ValueError(f"--env={self.env!r} is not a planning env; choose one of {list(PLAN_ENVS)}")
        if self._policy_error:
            raise ValueError(self._policy_error)
        if self.policy is None:
            raise ValueError("--policy.path=<claw checkpoint folder> is required")
        if self.policy.type != "claw":
            raise ValueError(f"--policy.path={self.policy.pretrained_path} is a {self.policy.type!r} checkpoint; "
                             f"{TOOL} needs a claw one (lerobot-train --policy.type=claw)")
        if self.output_dir is None:
            raise ValueError("--output_dir is required (results.jsonl, summary.json go there)")
        if self.lookup_dataset.repo_id is None or self.lookup_dataset.root is None:
            raise ValueError("--lookup_dataset.repo_id and --lookup_dataset.root are required: a dataset of the same "
                             f"env with the true action (claw-record-env --env={self.env} --mode=lookup)")
        for name in ("problems", "problem_length", "num_samples", "horizon", "iterations", "num_elites",
                     "execute", "max_iterations"):
            if getattr(self, name) < 1:
                raise ValueError(f"--{name}={getattr(self, name)} must be at least 1")
        if self.num_elites > self.num_samples or self.execute > self.horizon:
            raise ValueError("--num_elites must be <= --num_samples and --execute <= --horizon")
        if self.num_steps is not None and self.num_steps < 1:
            raise ValueError("--num_steps must be >= 1 (or unset for the checkpoint's)")

    def settings(self) -> dict:
        out = {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(self).items()
               if k not in ("policy", "lookup_dataset")}
        out["checkpoint"] = str(self.policy.pretrained_path)
        out["sampler"] = self.policy.sampler
        out["objective"] = getattr(self.policy, "objective", "claw")
        out["latent_space"] = SPACES.get(out["objective"])
        out["num_steps"] = self.num_steps or self.policy.num_sampling_steps
        out["lookup"] = {"repo_id": self.lookup_dataset.repo_id, "root": str(self.lookup_dataset.root),
                         "max_pairs": self.lookup_dataset.max_pairs}
        return out


def load_policy(cfg: PlanConfig):
    from lerobot_policy_claw.claw.modeling_claw import ClawPolicy

    path = cfg.policy.pretrained_path
    if not (Path(str(path)) / "model.safetensors").is_file() and Path(str(path)).exists():
        raise ValueError(f"--policy.path={path} has no model.safetensors; point it at a pretrained_model folder")
    return ClawPolicy.from_pretrained(str(path), config=cfg.policy).eval()


def make_rollout_fn(policy, num_steps: int, sampler: str, generator: torch.Generator):
    def rollout(obs: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        return policy.rollout(obs, z, num_steps=num_steps, generator=generator, sampler=sampler).cpu()

    return rollout


def run(cfg: PlanConfig) -> dict:
    """Plans (or resumes) `cfg.problems` problems; returns the summary written to summary.json."""
    cfg.validate()
    from claw_pipeline.common.lookup import build_lookup
    from claw_sim.plan_envs import make_plan_env

    out = Path(cfg.output_dir)
    settings = cfg.settings()
    done = load_results(out, settings, RESULT_KEYS)
    done = [r for r in done if r["problem"] < cfg.problems]
    out.mkdir(parents=True, exist_ok=True)
    write_atomic(out / "run.json", json.dumps(settings, indent=2) + "\n")
    finished = {r["problem"] for r in done}
    todo = [k for k in range(cfg.problems) if k not in finished]
    print(f"[{TOOL}] {cfg.env}: {len(finished)} of {cfg.problems} problems already in {out}; {len(todo)} to go",
          flush=True)
    env = make_plan_env(cfg.env, task=cfg.task, layout=cfg.layout)
    try:
        if todo:
            policy = load_policy(cfg)
            table = build_lookup(policy, cfg.lookup_dataset, env)
            print(f"[{TOOL}] lookup table: {len(table.latents)} latents of {cfg.lookup_dataset.root} "
                  f"(stride {table.windows.shape[1]})", flush=True)
        for k in todo:
            record = solve(cfg, k, env, policy, table, out, settings)
            done.append(record)
            done.sort(key=lambda r: r["problem"])
            write_atomic(out / "results.jsonl", "".join(json.dumps(r) + "\n" for r in done))
            rnd = record.get("random")
            print(f"[{TOOL}] problem {k + 1}/{cfg.problems} (seed {record['seed']}): claw "
                  f"{'success' if record['claw']['success'] else 'fail'} mse {record['claw']['final_mse']:.4f} "
                  f"(start {record['start_mse']:.4f}, {record['claw']['mpc_iterations']} MPC its, "
                  f"{record['claw']['seconds']:.1f} s)"
                  + (f"; random {'success' if rnd['success'] else 'fail'} mse {rnd['final_mse']:.4f}" if rnd else ""),
                  flush=True)
    finally:
        env.close()
    summary = plan_summary(done, settings)
    write_atomic(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    line = f"claw {fmt_rate(summary['claw'])}"
    if summary.get("random"):
        line += f", random {fmt_rate(summary['random'])}"
    print(f"[{TOOL}] {cfg.env}: success over {len(done)} problems: {line}; wrote {out / 'summary.json'}", flush=True)
    return summary


def fmt_rate(s: dict) -> str:
    sem = "n/a" if s["sem"] is None else f"{s['sem']:.2f}"
    return f"{s['success_rate']:.2f} ± {sem} ({s['successes']}/{s['n']})"


def plan_summary(records: list[dict], settings: dict) -> dict:
    summary = {"env": settings["env"], "problems": len(records), "settings": settings,
               "objective": settings.get("objective"), "latent_space": settings.get("latent_space"),
               "success": f"real frame pixel MSE to the goal < {settings['success_mse']} after an executed chunk"}
    for arm in ("claw", "random"):
        rows = [r[arm] for r in records if r.get(arm)]
        if rows:
            summary[arm] = success_summary([r["success"] for r in rows])
            summary[arm]["closer_than_start"] = success_summary(
                [r["best_mse"] < r["start_mse"] for r in rows])["success_rate"]
            summary[arm]["mean_final_mse"] = float(np.mean([r["final_mse"] for r in rows]))
    return summary


def solve(cfg: PlanConfig, k: int, env, policy, table, out: Path, settings: dict) -> dict:
    """Problem k: CLAW's MPC-CEM run, the random baseline, and (for the viz problem) the saved rollouts."""
    problem = mpc.make_problem(env, cfg.seed, k, cfg.problem_length, cfg.success_mse)
    generator = torch.Generator().manual_seed(problem.seed)
    rollout_fn = make_rollout_fn(policy, settings["num_steps"], settings["sampler"], generator)
    size = int(policy.config.image_size)
    recorder, iterations = None, []
    if k == cfg.viz_problem:
        recorder = mpc.CandidateRecorder(rollout_fn, mpc.to_model(problem.goal, size), cfg.viz_top_k)
        rollout_fn = recorder
    claw = mpc.run_plan(
        env, problem, rollout_fn, table, size, cfg.success_mse, execute=cfg.execute,
        max_iterations=cfg.max_iterations, generator=generator, on_iteration=iterations.append,
        horizon=cfg.horizon, num_samples=cfg.num_samples, num_elites=cfg.num_elites, iterations=cfg.iterations,
        latent_dim=int(policy.config.latent_dim), **latent_space(policy).cem_kwargs(cfg.horizon),
    )  # fmt: skip
    record = {"problem": k, "seed": problem.seed, "redraws": problem.attempt, "start_mse": problem.start_mse,
              "problem_actions": problem.actions, "claw": claw.to_json(), "finished_at": time.time()}
    if cfg.random_baseline:
        chunk = cfg.execute * int(table.windows.shape[1])
        record["random"] = mpc.run_random(env, problem, chunk, cfg.max_iterations, cfg.success_mse).to_json()
    if recorder is not None:
        from claw_pipeline.common.plan_view import save_viz

        save_viz(out, problem, recorder.calls, iterations, cfg.iterations, size, record)
    return record


@parser.wrap()
def _main(cfg: PlanConfig) -> dict:
    return run(cfg)


def main() -> None:
    logging.basicConfig(level=logging.WARNING)
    try:
        _main()
    except (ValueError, FileNotFoundError, RuntimeError) as err:
        print(f"{TOOL}: error: {err}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
