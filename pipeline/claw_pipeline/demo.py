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


import json
import logging
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from lerobot.configs import parser

from claw_pipeline.presets import TASKS, Preset, get_preset
from claw_pipeline.report import build_report, read_progress_scores, render_markdown, write_report
from claw_pipeline.stages import Stage, StageFailed, StageRunner, cli, expand_bare_flags

CKPT = Path("checkpoints/last/pretrained_model")
PROBE_PLAY_SEED = 900_000
IMAGENET_WEIGHTS = "ResNet18_Weights.IMAGENET1K_V1"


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


class Pipeline:
    """Builds the stage list of one demo run; every path of the run is an attribute here."""

    def __init__(self, cfg: DemoConfig):
        self.cfg = cfg
        self.p = cfg.resolved_preset()
        self.root = Path(cfg.output_dir).resolve()
        self.imagenet = cfg.imagenet_backbone if cfg.imagenet_backbone is not None else self.p.name == "gpu"
        d = self.root / "datasets"
        self.play = {emb: (f"local/claw_demo_play_{emb}", d / f"play_{emb}") for emb in ("ur5e", "hand")}
        self.merged = ("local/claw_demo_play", d / "play")
        # Evaluation only: never merged into the training play.
        self.probe_play = ("local/claw_demo_probe_play_ur5e", d / "probe_play_ur5e")
        self.latent = ("local/claw_demo_play_latent", d / "play_latent")
        # The play with its actions (states removed): the oracle's targets; `merged` is it without the action.
        self.play_actions = {emb: (f"local/claw_demo_play_actions_{emb}", d / f"play_actions_{emb}") for emb in self.play}
        self.play_actions_nostate = {emb: (f"local/claw_demo_play_actions_{emb}_nostate", d / f"play_actions_{emb}_nostate")
                                     for emb in self.play}
        self.merged_actions = ("local/claw_demo_play_actions", d / "play_actions")
        self.demos = {t: (f"local/claw_demo_{t}", d / f"demos_{t}") for t in cfg.tasks}
        t = self.root / "train"
        self.claw_run, self.pretrain_run = t / "claw", t / "claw_act_pretrain"
        self.finetune_runs = {task: t / f"claw_act_{task}" for task in cfg.tasks}
        self.scratch_runs = {task: t / f"scratch_{task}" for task in cfg.tasks}
        self.oracle_pretrain_run = t / "oracle_pretrain"
        self.oracle_runs = {task: t / f"oracle_{task}" for task in cfg.tasks}
        self.rows = ("scratch", "claw_act", "oracle") if cfg.oracle else ("scratch", "claw_act")
        self.diagnostics = self.root / "diagnostics" / "claw_diagnose.json"
        self.probe_diagnostics = self.root / "diagnostics" / "claw_diagnose_probe_play.json"
        self.evals = {row: {task: self.root / "eval" / f"{row}_{task}" for task in cfg.tasks}
                      for row in self.rows}
        self.rrd = self.root / "viz" / "claw_demo.rrd"

    # --- command builders -------------------------------------------------------------------------
    def _train(self, out: Path, dataset: tuple[str, Path], steps: int, batch: int, policy: list[str],
               workers: int = 0) -> list[str]:
        # No --dataset.video_backend: LeRobot's default decoder (torchcodec when its FFmpeg libraries
        # load, as after .ci/bootstrap; else pyav) decodes these videos in half pyav's time, which is
        # a third to a half of a CPU ACT step (docs/claw_act.md).
        return [
            cli("lerobot-train"), *policy,
            f"--dataset.repo_id={dataset[0]}", f"--dataset.root={dataset[1]}",
            f"--output_dir={out}", f"--steps={steps}", f"--batch_size={batch}", f"--save_freq={steps}",
            f"--log_freq={max(1, min(50, steps // 10))}", f"--num_workers={workers}", f"--seed={self.cfg.seed}",
            f"--policy.device={self.p.device}", "--policy.push_to_hub=false", "--wandb.enable=false",
        ]

    def _act_policy(self, stage: str) -> list[str]:
        backbone = IMAGENET_WEIGHTS if self.imagenet else "null"
        return ["--policy.type=claw_act", f"--policy.stage={stage}", *self.p.act_args,
                f"--policy.pretrained_backbone_weights={backbone}"]

    def _use_state(self) -> bool:
        """Whether the ACT rows see `observation.state`: the last `--policy.use_state=` of the preset's
        ACT flags (ACT's default: true). The oracle pretrains without it and must fine-tune with it."""
        value = "true"
        for arg in self.p.act_args:
            if arg.startswith("--policy.use_state="):
                value = arg.split("=", 1)[1].strip().lower()
        return value in ("true", "1", "yes")

    def _record_play(self, emb: str, offset: int, repo: str, root: Path, actions: bool) -> list[str]:
        # Play keeps the default (wide) layout: the CLAW results were measured on it. Disjoint seed
        # ranges: the two embodiments see different layouts, and neither sees the demos' (seeds from 0)
        # or lerobot-eval's (seeds from 1000) layouts; with or without actions, the same frames.
        return [cli("claw-sim-record"), "--mode=play", f"--embodiment={emb}",
                *(["--record_actions=true"] if actions else []),
                f"--episodes={self.p.play_episodes}", f"--play_steps={self.p.play_steps}",
                f"--seed={100_000 * (offset + 1)}", f"--repo_id={repo}", f"--root={root}",
                *self.p.extra_record_args]

    def _merge(self, out: tuple[str, Path], sources: list[tuple[str, Path]]) -> list[str]:
        repos = ",".join(r for r, _ in sources)
        roots = ",".join(str(r) for _, r in sources)
        return [cli("lerobot-edit-dataset"), f"--new_repo_id={out[0]}", f"--new_root={out[1]}",
                "--operation.type=merge", f"--operation.repo_ids=[{repos}]", f"--operation.roots=[{roots}]"]

    def _remove_feature(self, src: tuple[str, Path], out: tuple[str, Path], feature: str) -> list[str]:
        return [cli("lerobot-edit-dataset"), f"--repo_id={src[0]}", f"--root={src[1]}", f"--new_repo_id={out[0]}",
                f"--new_root={out[1]}", "--operation.type=remove_feature", f"--operation.feature_names=[{feature}]"]

    def _eval(self, ckpt: Path, task: str, out: Path) -> list[str]:
        length = self.p.eval_episode_length
        return [
            cli("lerobot-eval"), f"--policy.path={ckpt}", "--env.type=claw_ur5", f"--env.task={task}",
            f"--env.layout={self.p.layout}",
            f"--eval.n_episodes={self.p.eval_episodes}",
            f"--eval.batch_size={min(self.p.eval_batch_size, self.p.eval_episodes)}",
            "--eval.use_async_envs=false", f"--policy.device={self.p.device}", f"--output_dir={out}",
            *([f"--env.episode_length={length}"] if length else []),
        ]

    # --- stages -------------------------------------------------------------------------------------
    def stages(self) -> list[Stage]:
        p, s = self.p, []
        if self.cfg.oracle:
            # Play is recorded once, with its actions (the oracle's targets); the CLAW trains on a copy
            # with the action removed, so both rows see the same frames by construction.
            s += self._play_with_actions_stages()
            play_stage = "strip_actions"
            s.append(Stage(play_stage, "the action-free training play: remove action from the merged play",
                           self.merged[1], self._remove_feature(self.merged_actions, self.merged, "action"),
                           check=_dataset_check(self.merged[1], without=("action", "observation.state")),
                           deps=("merge_play_actions",)))
        else:
            play_stage = "merge_play"
            for offset, (emb, (repo, root)) in enumerate(self.play.items()):
                s.append(Stage(f"record_play_{emb}", f"record {p.play_episodes} play episodes ({emb})", root,
                               self._record_play(emb, offset, repo, root, actions=False),
                               check=_dataset_check(root)))
            s.append(Stage(play_stage, "merge robot + hand play", self.merged[1],
                           self._merge(self.merged, list(self.play.values())),
                           check=_dataset_check(self.merged[1]), deps=tuple(f"record_play_{e}" for e in self.play),
                           before=lambda: _same_robot_type([r for _, r in self.play.values()], "claw_tabletop_play")))
        if p.probe_play_episodes:
            # Seeds from 900,000: far from the training play (100,000 / 200,000 + episodes), the demos
            # (from 0) and lerobot-eval (from 1000), so the probe scores layouts nothing was trained on.
            repo, root = self.probe_play
            s.append(Stage("record_probe_play", f"record {p.probe_play_episodes} held-out play episodes with actions (ur5e)",
                           root, [cli("claw-sim-record"), "--mode=play", "--embodiment=ur5e", "--record_actions=true",
                                  f"--episodes={p.probe_play_episodes}", f"--play_steps={p.play_steps}",
                                  f"--seed={PROBE_PLAY_SEED}", f"--repo_id={repo}", f"--root={root}",
                                  *p.extra_record_args],
                           check=_dataset_check(root)))
        s.append(Stage("train_claw", f"train claw ({p.claw_steps} steps)", self.claw_run,
                       self._train(self.claw_run, self.merged, p.claw_steps, p.claw_batch_size,
                                   ["--policy.type=claw", *p.claw_args,
                                    f"--policy.adversarial_steps={p.claw_steps}"],  # δ reaches its cap at the end
                                   workers=p.claw_num_workers),
                       check=_ckpt_check(self.claw_run), deps=(play_stage,)))
        claw_ckpt = self.claw_run / CKPT
        s.append(Stage("diagnose_claw", "claw-diagnose (ΔPSNR, leakage, latent spread)", self.diagnostics,
                       [cli("claw-diagnose"), f"--policy.path={claw_ckpt}", f"--dataset.repo_id={self.merged[0]}",
                        f"--dataset.root={self.merged[1]}", f"--output={self.diagnostics}"],
                       check=_json_check(self.diagnostics), deps=("train_claw",)))
        if p.probe_play_episodes:
            s.append(Stage("diagnose_probe", "claw-diagnose action probe on held-out play with actions",
                           self.probe_diagnostics,
                           [cli("claw-diagnose"), f"--policy.path={claw_ckpt}", f"--dataset.repo_id={self.probe_play[0]}",
                            f"--dataset.root={self.probe_play[1]}", "--dataset.video_backend=pyav",
                            f"--output={self.probe_diagnostics}"],
                           check=_probe_check(self.probe_diagnostics), deps=("train_claw", "record_probe_play")))
        s.append(Stage("relabel", "claw-relabel play → latent actions", self.latent[1],
                       [cli("claw-relabel"), f"--dataset.repo_id={self.merged[0]}", f"--dataset.root={self.merged[1]}",
                        f"--policy.path={claw_ckpt}", f"--output_repo_id={self.latent[0]}",
                        f"--output_root={self.latent[1]}"],
                       check=_dataset_check(self.latent[1]), deps=("train_claw",)))
        s.append(Stage("pretrain_claw_act", f"pretrain claw_act on latents ({p.pretrain_steps} steps)",
                       self.pretrain_run,
                       self._train(self.pretrain_run, self.latent, p.pretrain_steps, p.act_batch_size,
                                   self._act_policy("pretrain")),
                       check=_ckpt_check(self.pretrain_run), deps=("relabel",)))
        if self.cfg.oracle:
            s.append(Stage("pretrain_oracle", f"pretrain the oracle claw_act on the play's true actions ({p.pretrain_steps} steps)",
                           self.oracle_pretrain_run,
                           self._train(self.oracle_pretrain_run, self.merged_actions, p.pretrain_steps, p.act_batch_size,
                                       [*self._act_policy("pretrain"), "--policy.pretrain_targets=actions",
                                        "--policy.use_state=false"]),
                           check=_ckpt_check(self.oracle_pretrain_run), deps=("merge_play_actions",)))
        for task, (repo, root) in self.demos.items():
            s.append(Stage(f"record_demos_{task}", f"record {p.demo_episodes} teleop demos ({task}, {p.layout} layout)", root,
                           [cli("claw-sim-record"), f"--task={task}", f"--episodes={p.demo_episodes}",
                            f"--layout={p.layout}", f"--repo_id={repo}", f"--root={root}", *p.extra_record_args],
                           check=_dataset_check(root)))
        for task, (repo, root) in self.demos.items():
            ft = self.finetune_runs[task]
            s.append(Stage(f"finetune_{task}", f"fine-tune claw_act on {task} ({p.finetune_steps} steps)", ft,
                           self._train(ft, (repo, root), p.finetune_steps, p.act_batch_size,
                                       [f"--policy.path={self.pretrain_run / CKPT}", "--policy.stage=finetune"]),
                           check=_ckpt_check(ft), deps=("pretrain_claw_act", f"record_demos_{task}")))
            sc = self.scratch_runs[task]
            s.append(Stage(f"scratch_{task}", f"train scratch ACT on {task} ({p.scratch_steps} steps)", sc,
                           self._train(sc, (repo, root), p.scratch_steps, p.act_batch_size,
                                       self._act_policy("scratch")),
                           check=_ckpt_check(sc), deps=(f"record_demos_{task}",)))
            if self.cfg.oracle:
                # Exactly claw_act's fine-tune, from the oracle checkpoint. That one was pretrained
                # without the state, so the rows' use_state is given back explicitly (docs/claw_act.md).
                orc = self.oracle_runs[task]
                s.append(Stage(f"finetune_oracle_{task}", f"fine-tune the oracle on {task} ({p.finetune_steps} steps)", orc,
                               self._train(orc, (repo, root), p.finetune_steps, p.act_batch_size,
                                           [f"--policy.path={self.oracle_pretrain_run / CKPT}", "--policy.stage=finetune",
                                            f"--policy.use_state={str(self._use_state()).lower()}"]),
                               check=_ckpt_check(orc), deps=("pretrain_oracle", f"record_demos_{task}")))
        runs = {"scratch": (self.scratch_runs, "scratch_{}"), "claw_act": (self.finetune_runs, "finetune_{}"),
                "oracle": (self.oracle_runs, "finetune_oracle_{}")}
        for task in self.cfg.tasks:
            for row in self.rows:
                run, dep = runs[row][0][task], runs[row][1].format(task)
                out = self.evals[row][task]
                s.append(Stage(f"eval_{row}_{task}", f"lerobot-eval {row} on {task} ({p.eval_episodes} trials)", out,
                               self._eval(run / CKPT, task, out), check=_eval_check(out), deps=(dep,)))
        if self.cfg.viz:
            first_task = self.cfg.tasks[0]
            viz = [cli("claw-viz"), "--view=all", f"--dataset.repo_id={self.latent[0]}",
                   f"--dataset.root={self.latent[1]}", f"--claw_path={claw_ckpt}",
                   f"--policy_path={self.finetune_runs[first_task] / CKPT}", f"--task={first_task}",
                   "--episode=0", f"--target_episode={p.play_episodes}", f"--horizon={p.viz_horizon}",
                   f"--layout={p.layout}", f"--device={p.device}", f"--output={self.rrd}"]
            if p.viz_sampling_steps is not None:
                viz.append(f"--num_sampling_steps={p.viz_sampling_steps}")
            if p.eval_episode_length:
                viz.append(f"--max_steps={p.eval_episode_length}")
            s.append(Stage("viz", "claw-viz: episode, imagination, transfer, retrieval, policy", self.rrd, viz,
                           deps=("relabel", f"finetune_{first_task}")))
        return s

    def _play_with_actions_stages(self) -> list[Stage]:
        """The training play with its true actions (the oracle row's targets): each embodiment recorded
        with `--record_actions=true`, `observation.state` removed from both (its shape differs between
        the embodiments, 7 vs 4, so they would not merge), then merged."""
        p, s = self.p, []
        for offset, (emb, (repo, root)) in enumerate(self.play_actions.items()):
            s.append(Stage(f"record_play_actions_{emb}", f"record {p.play_episodes} play episodes with actions ({emb})",
                           root, self._record_play(emb, offset, repo, root, actions=True), check=_dataset_check(root)))
        for emb, src in self.play_actions.items():
            out = self.play_actions_nostate[emb]
            s.append(Stage(f"strip_state_{emb}", f"remove observation.state from the play with actions ({emb})", out[1],
                           self._remove_feature(src, out, "observation.state"),
                           check=_dataset_check(out[1], without=("observation.state",), needs=("action",)),
                           deps=(f"record_play_actions_{emb}",)))
        sources = list(self.play_actions_nostate.values())
        s.append(Stage("merge_play_actions", "merge robot + hand play with actions", self.merged_actions[1],
                       self._merge(self.merged_actions, sources),
                       check=_dataset_check(self.merged_actions[1], needs=("action",)),
                       deps=tuple(f"strip_state_{e}" for e in self.play),
                       before=lambda: _same_robot_type([r for _, r in sources], "claw_tabletop_play")))
        return s

    def paths(self) -> dict[str, str]:
        out = {"claw checkpoint": self.claw_run / CKPT, "claw_act pretrained": self.pretrain_run / CKPT}
        for task in self.cfg.tasks:
            out[f"claw_act fine-tuned ({task})"] = self.finetune_runs[task] / CKPT
            out[f"scratch ({task})"] = self.scratch_runs[task] / CKPT
            if self.cfg.oracle:
                out[f"oracle fine-tuned ({task})"] = self.oracle_runs[task] / CKPT
        if self.cfg.oracle:
            out["oracle pretrained"] = self.oracle_pretrain_run / CKPT
            out["merged play dataset with actions (oracle)"] = self.merged_actions[1]
        for emb, (_, root) in (self.play_actions if self.cfg.oracle else self.play).items():
            out[f"play dataset ({emb})"] = root
        out["merged play dataset" + (" (action removed)" if self.cfg.oracle else "")] = self.merged[1]
        if self.p.probe_play_episodes:
            out["probe play dataset (with actions)"] = self.probe_play[1]
        out["relabelled play dataset"] = self.latent[1]
        for task, (_, root) in self.demos.items():
            out[f"demos ({task})"] = root
        out["diagnostics"] = self.diagnostics
        if self.p.probe_play_episodes:
            out["action probe diagnostics"] = self.probe_diagnostics
        if self.cfg.viz:
            out["rerun recording"] = self.rrd
        out["logs"] = self.root / "logs"
        return {k: str(v) for k, v in out.items()}


def _same_robot_type(roots: list[Path], name: str) -> None:
    """LeRobot's merge refuses datasets whose `robot_type` differs, and claw-sim-record tags play with
    its embodiment (ur5e / hand). Play is image-only, so the tag is only a label: give both one name
    (the embodiment stays in each episode's task text `play <embodiment>`)."""
    infos = [Path(r) / "meta" / "info.json" for r in roots]
    metas = [json.loads(p.read_text()) for p in infos]
    if len({m.get("robot_type") for m in metas}) > 1:
        for path, meta in zip(infos, metas, strict=True):
            meta["robot_type"] = name
            path.write_text(json.dumps(meta, indent=4))


def _dataset_check(root: Path, needs: tuple[str, ...] = (), without: tuple[str, ...] = ()):
    def check() -> None:
        info = root / "meta" / "info.json"
        if not info.is_file():
            raise FileNotFoundError(f"no LeRobotDataset at {root} (missing {info})")
        meta = json.loads(info.read_text())
        if meta.get("total_frames", 0) <= 0:
            raise ValueError(f"the dataset at {root} has no frames")
        features = meta.get("features", {})
        missing, extra = [k for k in needs if k not in features], [k for k in without if k in features]
        if missing or extra:
            raise ValueError(f"the dataset at {root} lacks {missing} / still has {extra} (features: {sorted(features)})")
    return check


def _ckpt_check(run: Path):
    def check() -> None:
        weights = run / CKPT / "model.safetensors"
        if not weights.is_file():
            raise FileNotFoundError(f"no checkpoint weights at {weights}")
    return check


def _json_check(path: Path):
    def check() -> None:
        json.loads(Path(path).read_text())
    return check


def _probe_check(path: Path):
    def check() -> None:
        result = json.loads(Path(path).read_text())
        if "action_probe" not in result:
            raise ValueError(f"{path} has no action_probe: {result.get('action_probe_note', 'no note either')}")
    return check


def _eval_check(out: Path):
    def check() -> None:
        read_progress_scores(out / "eval_info.json")
    return check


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
