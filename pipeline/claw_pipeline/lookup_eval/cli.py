"""`claw-lookup-eval`: a latent BC policy in a Table 1 task, its latents turned into actions by
nearest-neighbour lookup (paper §4.3.1), or the Random row.

    claw-lookup-eval --policy.path=<claw_latent_bc ckpt> --lam.path=<claw / lapo / adaworld ckpt> \\
        --lookup_dataset.repo_id=local/crafter_lookup --lookup_dataset.root=data/crafter_lookup \\
        --task=greedy_wood --episodes=200 --seed=500000 --output_dir=outputs/lookup/claw_greedy
    claw-lookup-eval --random=true --task=open_drawer --episodes=200 --output_dir=outputs/lookup/random_open

Episode i is played from seed `--seed + i`. Every step the policy predicts z from the current frame;
z's nearest latent in the lookup table (`claw_pipeline.common.lookup.build_lookup`: the lookup set's (o_i, o_{i+s})
pairs encoded by `--lam.path`, the LAM that labelled the policy's training data) gives the s true
actions that are executed. `--random=true` executes uniformly random actions instead.

Output (`--output_dir`): `run.json` (the settings; a rerun with other ones is refused),
`results.jsonl` (one line per finished episode, rewritten atomically; a rerun skips finished
episodes, a larger `--episodes` adds episodes), `summary.json` (success rate ± SEM, mean wood).
"""

# No `from __future__ import annotations`: parser.wrap() reads the real annotation of the config argument.

import json
import logging
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from lerobot.configs import parser

from claw_pipeline.common.lookup import LookupDatasetConfig
from claw_pipeline.common.resume import load_results, write_atomic
from claw_pipeline.common.stats import score_summary, success_summary
from claw_sim.benchmarks.lookup_tasks import TASKS, make_task_env, play_episode

TOOL = "claw-lookup-eval"
RESULT_KEYS = ("task", "seed", "max_steps", "render", "random", "policy", "lam", "lookup")


@dataclass
class CheckpointRef:
    path: Path | None = None  # a pretrained_model folder


@dataclass
class LookupEvalConfig:
    policy: CheckpointRef = field(default_factory=CheckpointRef)  # the claw_latent_bc checkpoint
    lam: CheckpointRef = field(default_factory=CheckpointRef)  # the claw checkpoint whose LAM labelled its data
    lookup_dataset: LookupDatasetConfig = field(default_factory=LookupDatasetConfig)
    task: str | None = None  # greedy_wood | single_wood | open_drawer | close_drawer | push_button
    env: str | None = None  # optional: must be the task's env (crafter | ogbench_scene)
    episodes: int = 10
    seed: int = 500_000  # episode i from seed + i (held out from the recorders' training and lookup seeds)
    max_steps: int | None = None  # per episode; None: Crafter 500, OGBench 1001
    render: str = "default"  # ogbench_scene: default | fast | flat, as the training data was recorded
    random: bool = False  # the Random row: uniformly random actions, no checkpoints
    device: str = "cpu"
    output_dir: Path | None = None

    def validate(self) -> None:
        if self.task not in TASKS:
            raise ValueError(f"--task={self.task!r} is not a Table 1 task; choose one of {list(TASKS)}")
        if self.env is not None and self.env != TASKS[self.task]:
            raise ValueError(f"--task={self.task} is an {TASKS[self.task]} task, not {self.env}")
        if self.output_dir is None:
            raise ValueError("--output_dir is required (results.jsonl, summary.json go there)")
        if self.episodes < 1 or (self.max_steps is not None and self.max_steps < 1):
            raise ValueError("--episodes and --max_steps must be at least 1")
        if self.random:
            return
        for flag, ref, kind in (("--policy.path", self.policy, "claw_latent_bc"), ("--lam.path", self.lam, "claw")):
            if ref.path is None or not (Path(ref.path) / "config.json").is_file():
                raise ValueError(f"{flag}={ref.path} is not a checkpoint folder (no config.json); give a {kind} "
                                 "pretrained_model folder, or --random=true")
            found = json.loads((Path(ref.path) / "config.json").read_text()).get("type")
            if found != kind:
                raise ValueError(f"{flag}={ref.path} is a {found!r} checkpoint; {TOOL} needs a {kind} one there")
        check_same_lam(Path(self.policy.path), Path(self.lam.path))
        if self.lookup_dataset.repo_id is None or self.lookup_dataset.root is None:
            raise ValueError("--lookup_dataset.repo_id and --lookup_dataset.root are required: a dataset of the task "
                             f"with the true action (claw-record-env --env={TASKS[self.task]} --mode=lookup)")

    def settings(self) -> dict:
        out = {"task": self.task, "env": TASKS[self.task], "seed": self.seed, "max_steps": self.max_steps,
               "render": self.render, "random": self.random, "episodes": self.episodes}
        out["policy"] = None if self.random else str(Path(self.policy.path).resolve())
        out["lam"] = None if self.random else str(Path(self.lam.path).resolve())
        out["lookup"] = None if self.random else {"repo_id": self.lookup_dataset.repo_id,
                                                  "root": str(Path(self.lookup_dataset.root).resolve()),
                                                  "max_pairs": self.lookup_dataset.max_pairs}
        return out


def check_same_lam(policy: Path, lam: Path) -> None:
    """The lookup must speak the latents the policy learnt: when the policy's training dataset is a
    claw-relabel output (train_config.json → dataset root → meta/claw_relabel.json), its LAM's
    weights must be --lam.path's."""
    from claw_dataset_tools.relabel.lam import checkpoint_identity

    train_config = policy / "train_config.json"
    if not train_config.is_file():
        return
    root = (json.loads(train_config.read_text()).get("dataset") or {}).get("root")
    meta = Path(root) / "meta" / "claw_relabel.json" if root else None
    if meta is None or not meta.is_file():
        return
    labelled = json.loads(meta.read_text()).get("lam", {})
    if labelled.get("sha256") != checkpoint_identity(str(lam))["sha256"]:
        raise ValueError(f"--policy.path={policy} was trained on latents of another LAM ({labelled.get('path')}, per "
                         f"{meta}) than --lam.path={lam}: give the LAM that relabelled its training data")


def latent_bc_actor(cfg: LookupEvalConfig, env):
    """act(frame, rng) -> (s, A) actions: the policy's latent, its nearest lookup latent's actions."""
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import make_pre_post_processors

    import lerobot_policy_claw  # noqa: F401  (registers the types)
    from claw_pipeline.common.lookup import build_lookup
    from lerobot_policy_claw.claw.modeling_claw import ClawPolicy
    from lerobot_policy_claw.claw_latent_bc.modeling_claw_latent_bc import ClawLatentBCPolicy

    lam_cfg = PreTrainedConfig.from_pretrained(str(cfg.lam.path))
    lam_cfg.device = cfg.device
    lam = ClawPolicy.from_pretrained(str(cfg.lam.path), config=lam_cfg).eval()
    table = build_lookup(lam, cfg.lookup_dataset, env)
    del lam
    bc_cfg = PreTrainedConfig.from_pretrained(str(cfg.policy.path))
    bc_cfg.device = cfg.device
    bc = ClawLatentBCPolicy.from_pretrained(str(cfg.policy.path), config=bc_cfg).eval()
    if table.latents.shape[1] != bc.config.latent_dim:
        raise ValueError(f"--policy.path predicts {bc.config.latent_dim}-d latents but --lam.path gives "
                         f"{table.latents.shape[1]}-d ones: use the LAM that relabelled the policy's training data")
    pre, post = make_pre_post_processors(bc_cfg, pretrained_path=str(cfg.policy.path),
                                         preprocessor_overrides={"device_processor": {"device": cfg.device}})
    key = bc.config.camera_key
    print(f"[{TOOL}] lookup table: {len(table.latents)} latents of {cfg.lookup_dataset.root} "
          f"(stride {table.windows.shape[1]})", flush=True)

    def predict(frame: np.ndarray) -> torch.Tensor:
        image = torch.from_numpy(np.ascontiguousarray(frame)).permute(2, 0, 1).float() / 255.0
        with torch.no_grad():
            return post(bc.select_action(pre({key: image})))

    return lookup_actor(predict, table)


def lookup_actor(predict, table):
    """act(frame, rng) -> (s, A): the true actions behind the lookup latent nearest to predict(frame)."""
    def act(frame: np.ndarray, rng) -> np.ndarray:
        z = predict(frame)
        return table.actions_for(z.reshape(1, -1).float())[0]

    return act


def random_actor(env):
    return lambda frame, rng: env.random_action(rng)[None]


def summarise_episodes(records: list[dict], settings: dict) -> dict:
    out = {"task": settings["task"], "env": settings["env"], "episodes": len(records),
           "row": "random" if settings["random"] else "latent_bc", "settings": settings,
           "success": success_summary([bool(r["success"]) for r in records])}
    if records and "wood" in records[0]:
        out["wood"] = score_summary([float(r["wood"]) for r in records])
    out["mean_steps"] = float(np.mean([r["steps"] for r in records])) if records else None
    return out


def run(cfg: LookupEvalConfig) -> dict:
    cfg.validate()
    out = Path(cfg.output_dir)
    settings = cfg.settings()
    done = [r for r in load_results(out, settings, RESULT_KEYS) if r["episode"] < cfg.episodes]
    out.mkdir(parents=True, exist_ok=True)
    write_atomic(out / "run.json", json.dumps(settings, indent=2) + "\n")
    finished = {r["episode"] for r in done}
    todo = [i for i in range(cfg.episodes) if i not in finished]
    print(f"[{TOOL}] {cfg.task}: {len(finished)} of {cfg.episodes} episodes already in {out}; {len(todo)} to go",
          flush=True)
    env = make_task_env(cfg.task, cfg.max_steps, cfg.render)
    try:
        if todo:
            act = random_actor(env) if cfg.random else latent_bc_actor(cfg, env)
        for i in todo:
            start = time.perf_counter()
            record = {"episode": i, "seed": cfg.seed + i, **play_episode(env, cfg.seed + i, act)}
            record.update(seconds=time.perf_counter() - start, finished_at=time.time())
            done = sorted([*done, record], key=lambda r: r["episode"])
            write_atomic(out / "results.jsonl", "".join(json.dumps(r) + "\n" for r in done))
            print(f"[{TOOL}] episode {i + 1}/{cfg.episodes} (seed {record['seed']}): "
                  f"{'success' if record['success'] else 'fail'} in {record['steps']} steps"
                  + (f", wood {record['wood']}" if "wood" in record else "") + f" ({record['seconds']:.1f} s)", flush=True)
    finally:
        env.close()
    summary = summarise_episodes(done, settings)
    write_atomic(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    s = summary["success"]
    print(f"[{TOOL}] {cfg.task}: success {s['successes']}/{s['n']} ({100 * s['success_rate']:.1f} %)"
          + (f", mean wood {summary['wood']['mean']:.2f}" if "wood" in summary else "")
          + f"; wrote {out / 'summary.json'}", flush=True)
    return summary


@parser.wrap()
def _main(cfg: LookupEvalConfig) -> dict:
    return run(cfg)


def main() -> None:
    logging.basicConfig(level=logging.WARNING)
    try:
        _main()
    except (ValueError, FileNotFoundError) as err:
        print(f"{TOOL}: error: {err}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
