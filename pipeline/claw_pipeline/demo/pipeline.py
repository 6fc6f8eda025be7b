"""The stage list of one `claw-demo` run: every dataset, training run and evaluation as a `Stage` of a
public command (claw-sim-record, lerobot-edit-dataset, lerobot-train, claw-diagnose, claw-relabel,
lerobot-eval, claw-viz), with its inputs as dependencies and a check of its output."""

import json
from pathlib import Path
from typing import TYPE_CHECKING

from claw_pipeline.common.checks import CKPT, ckpt_check, dataset_check, json_check
from claw_pipeline.common.datasets import merge_command, same_robot_type
from claw_pipeline.common.stages import Stage, cli
from claw_pipeline.demo.report import read_progress_scores

if TYPE_CHECKING:
    from claw_pipeline.demo.cli import DemoConfig

PROBE_PLAY_SEED = 900_000
IMAGENET_WEIGHTS = "ResNet18_Weights.IMAGENET1K_V1"


class Pipeline:
    """Builds the stage list of one demo run; every path of the run is an attribute here."""

    def __init__(self, cfg: "DemoConfig"):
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
        # a third to a half of a CPU ACT step (docs/log/2026-12-16-act-scratch.md).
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
        return merge_command(out, sources)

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
        """Every stage of the run, in the order the runner starts them when their inputs are ready."""
        s, play_stage = self._play_stages()
        s += self._claw_stages(play_stage)
        s += self._pretrain_stages()
        s += self._demo_and_finetune_stages()
        s += self._eval_stages()
        if self.cfg.viz:
            s.append(self._viz_stage())
        return s

    def _play_stages(self) -> tuple[list[Stage], str]:
        """The action-free training play (and the held-out probe play); returns them and the name of
        the stage that finishes the training play."""
        p, s = self.p, []
        if self.cfg.oracle:
            # Play is recorded once, with its actions (the oracle's targets); the CLAW trains on a copy
            # with the action removed, so both rows see the same frames by construction.
            s += self._play_with_actions_stages()
            play_stage = "strip_actions"
            s.append(Stage(play_stage, "the action-free training play: remove action from the merged play",
                           self.merged[1], self._remove_feature(self.merged_actions, self.merged, "action"),
                           check=dataset_check(self.merged[1], without=("action", "observation.state")),
                           deps=("merge_play_actions",)))
        else:
            play_stage = "merge_play"
            for offset, (emb, (repo, root)) in enumerate(self.play.items()):
                s.append(Stage(f"record_play_{emb}", f"record {p.play_episodes} play episodes ({emb})", root,
                               self._record_play(emb, offset, repo, root, actions=False),
                               check=dataset_check(root)))
            s.append(Stage(play_stage, "merge robot + hand play", self.merged[1],
                           self._merge(self.merged, list(self.play.values())),
                           check=dataset_check(self.merged[1]), deps=tuple(f"record_play_{e}" for e in self.play),
                           before=lambda: same_robot_type([r for _, r in self.play.values()], "claw_tabletop_play")))
        if p.probe_play_episodes:
            # Seeds from 900,000: far from the training play (100,000 / 200,000 + episodes), the demos
            # (from 0) and lerobot-eval (from 1000), so the probe scores layouts nothing was trained on.
            repo, root = self.probe_play
            s.append(Stage("record_probe_play", f"record {p.probe_play_episodes} held-out play episodes with actions (ur5e)",
                           root, [cli("claw-sim-record"), "--mode=play", "--embodiment=ur5e", "--record_actions=true",
                                  f"--episodes={p.probe_play_episodes}", f"--play_steps={p.play_steps}",
                                  f"--seed={PROBE_PLAY_SEED}", f"--repo_id={repo}", f"--root={root}",
                                  *p.extra_record_args],
                           check=dataset_check(root)))
        return s, play_stage

    def _claw_stages(self, play_stage: str) -> list[Stage]:
        """Train CLAW, diagnose it (and probe it on held-out play with actions), relabel the play."""
        p, s = self.p, []
        s.append(Stage("train_claw", f"train claw ({p.claw_steps} steps)", self.claw_run,
                       self._train(self.claw_run, self.merged, p.claw_steps, p.claw_batch_size,
                                   ["--policy.type=claw", *p.claw_args,
                                    f"--policy.adversarial_steps={p.claw_steps}"],  # δ reaches its cap at the end
                                   workers=p.claw_num_workers),
                       check=ckpt_check(self.claw_run), deps=(play_stage,)))
        claw_ckpt = self.claw_run / CKPT
        s.append(Stage("diagnose_claw", "claw-diagnose (ΔPSNR, leakage, latent spread)", self.diagnostics,
                       [cli("claw-diagnose"), f"--policy.path={claw_ckpt}", f"--dataset.repo_id={self.merged[0]}",
                        f"--dataset.root={self.merged[1]}", f"--output={self.diagnostics}"],
                       check=json_check(self.diagnostics), deps=("train_claw",)))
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
                       check=dataset_check(self.latent[1]), deps=("train_claw",)))
        return s

    def _pretrain_stages(self) -> list[Stage]:
        """Pretrain claw_act on the latents (and the oracle on the play's true actions)."""
        p, s = self.p, []
        s.append(Stage("pretrain_claw_act", f"pretrain claw_act on latents ({p.pretrain_steps} steps)",
                       self.pretrain_run,
                       self._train(self.pretrain_run, self.latent, p.pretrain_steps, p.act_batch_size,
                                   self._act_policy("pretrain")),
                       check=ckpt_check(self.pretrain_run), deps=("relabel",)))
        if self.cfg.oracle:
            s.append(Stage("pretrain_oracle", f"pretrain the oracle claw_act on the play's true actions ({p.pretrain_steps} steps)",
                           self.oracle_pretrain_run,
                           self._train(self.oracle_pretrain_run, self.merged_actions, p.pretrain_steps, p.act_batch_size,
                                       [*self._act_policy("pretrain"), "--policy.pretrain_targets=actions",
                                        "--policy.use_state=false"]),
                           check=ckpt_check(self.oracle_pretrain_run), deps=("merge_play_actions",)))
        return s

    def _demo_and_finetune_stages(self) -> list[Stage]:
        """Per task: record the teleop demos, fine-tune claw_act (and the oracle), train scratch."""
        p, s = self.p, []
        for task, (repo, root) in self.demos.items():
            s.append(Stage(f"record_demos_{task}", f"record {p.demo_episodes} teleop demos ({task}, {p.layout} layout)", root,
                           [cli("claw-sim-record"), f"--task={task}", f"--episodes={p.demo_episodes}",
                            f"--layout={p.layout}", f"--repo_id={repo}", f"--root={root}", *p.extra_record_args],
                           check=dataset_check(root)))
        for task, (repo, root) in self.demos.items():
            ft = self.finetune_runs[task]
            s.append(Stage(f"finetune_{task}", f"fine-tune claw_act on {task} ({p.finetune_steps} steps)", ft,
                           self._train(ft, (repo, root), p.finetune_steps, p.act_batch_size,
                                       [f"--policy.path={self.pretrain_run / CKPT}", "--policy.stage=finetune"]),
                           check=ckpt_check(ft), deps=("pretrain_claw_act", f"record_demos_{task}")))
            sc = self.scratch_runs[task]
            s.append(Stage(f"scratch_{task}", f"train scratch ACT on {task} ({p.scratch_steps} steps)", sc,
                           self._train(sc, (repo, root), p.scratch_steps, p.act_batch_size,
                                       self._act_policy("scratch")),
                           check=ckpt_check(sc), deps=(f"record_demos_{task}",)))
            if self.cfg.oracle:
                # Exactly claw_act's fine-tune, from the oracle checkpoint. That one was pretrained
                # without the state, so the rows' use_state is given back explicitly (docs/reference/claw_act.md).
                orc = self.oracle_runs[task]
                s.append(Stage(f"finetune_oracle_{task}", f"fine-tune the oracle on {task} ({p.finetune_steps} steps)", orc,
                               self._train(orc, (repo, root), p.finetune_steps, p.act_batch_size,
                                           [f"--policy.path={self.oracle_pretrain_run / CKPT}", "--policy.stage=finetune",
                                            f"--policy.use_state={str(self._use_state()).lower()}"]),
                               check=ckpt_check(orc), deps=("pretrain_oracle", f"record_demos_{task}")))
        return s

    def _eval_stages(self) -> list[Stage]:
        """lerobot-eval of every row on every task."""
        p, s = self.p, []
        runs = {"scratch": (self.scratch_runs, "scratch_{}"), "claw_act": (self.finetune_runs, "finetune_{}"),
                "oracle": (self.oracle_runs, "finetune_oracle_{}")}
        for task in self.cfg.tasks:
            for row in self.rows:
                run, dep = runs[row][0][task], runs[row][1].format(task)
                out = self.evals[row][task]
                s.append(Stage(f"eval_{row}_{task}", f"lerobot-eval {row} on {task} ({p.eval_episodes} trials)", out,
                               self._eval(run / CKPT, task, out), check=_eval_check(out), deps=(dep,)))
        return s

    def _viz_stage(self) -> Stage:
        """The claw-viz recording: the relabelled play and the first task's fine-tuned policy."""
        p = self.p
        first_task = self.cfg.tasks[0]
        claw_ckpt = self.claw_run / CKPT
        viz = [cli("claw-viz"), "--view=all", f"--dataset.repo_id={self.latent[0]}",
               f"--dataset.root={self.latent[1]}", f"--claw_path={claw_ckpt}",
               f"--policy_path={self.finetune_runs[first_task] / CKPT}", f"--task={first_task}",
               "--episode=0", f"--target_episode={p.play_episodes}", f"--horizon={p.viz_horizon}",
               f"--layout={p.layout}", f"--device={p.device}", f"--output={self.rrd}"]
        if p.viz_sampling_steps is not None:
            viz.append(f"--num_sampling_steps={p.viz_sampling_steps}")
        if p.eval_episode_length:
            viz.append(f"--max_steps={p.eval_episode_length}")
        return Stage("viz", "claw-viz: episode, imagination, transfer, retrieval, policy", self.rrd, viz,
                     deps=("relabel", f"finetune_{first_task}"))

    def _play_with_actions_stages(self) -> list[Stage]:
        """The training play with its true actions (the oracle row's targets): each embodiment recorded
        with `--record_actions=true`, `observation.state` removed from both (its shape differs between
        the embodiments, 7 vs 4, so they would not merge), then merged."""
        p, s = self.p, []
        for offset, (emb, (repo, root)) in enumerate(self.play_actions.items()):
            s.append(Stage(f"record_play_actions_{emb}", f"record {p.play_episodes} play episodes with actions ({emb})",
                           root, self._record_play(emb, offset, repo, root, actions=True), check=dataset_check(root)))
        for emb, src in self.play_actions.items():
            out = self.play_actions_nostate[emb]
            s.append(Stage(f"strip_state_{emb}", f"remove observation.state from the play with actions ({emb})", out[1],
                           self._remove_feature(src, out, "observation.state"),
                           check=dataset_check(out[1], without=("observation.state",), needs=("action",)),
                           deps=(f"record_play_actions_{emb}",)))
        sources = list(self.play_actions_nostate.values())
        s.append(Stage("merge_play_actions", "merge robot + hand play with actions", self.merged_actions[1],
                       self._merge(self.merged_actions, sources),
                       check=dataset_check(self.merged_actions[1], needs=("action",)),
                       deps=tuple(f"strip_state_{e}" for e in self.play),
                       before=lambda: same_robot_type([r for _, r in sources], "claw_tabletop_play")))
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
