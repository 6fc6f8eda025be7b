"""Size presets of `claw-paper-eval --table=3`: the paper's latent-action pretraining protocol on the
UR5 tasks of the MuJoCo replica.

`quick` is the test-suite smoke run (every row and stage, a few minutes, numbers meaningless), `cpu`
is the 2-core recipe (the regime of docs/reference/claw-paper-eval.md, "Table 3": `wide` layouts, 200 action-free task
videos per task, K = 20 labelled demos, the data-efficiency curve on Push), `gpu` gives every row the
full treatment (three training seeds, every task on the curve, the paper-sized CLAW, an ImageNet
ResNet-18). Every size can be overridden from the command line (`PaperEvalConfig`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from claw_pipeline.common.recipes import CPU_ACT, CPU_CLAW_ARGS, QUICK_CLAW_ARGS, TASKS, TINY_ACT

# Table 3's columns, in the paper's order.
TABLE3_TASKS = TASKS
# The rows whose LAM is trained on the action-free play (and how each is made: the only difference
# between them). AdaWorld is two runs: its β-VAE LAM (`adaworld_s1`), then a diffusion world model on
# that frozen LAM (`--policy.lam_path`), as Tables 1, 2 and 7.
LAM_ROWS = {
    "claw": ("--policy.adversarial=true",),
    "claw_no_adv": ("--policy.adversarial=false",),
    "lapa": ("--policy.objective=lapo",),
    "adaworld": ("--policy.objective=adaworld",),
}
# Every row in the report's order. `claw_play` is ACT pretrained on CLAW's latents of the *play*
# instead of the task videos (the other pretraining source); `oracle` on the task videos' true actions.
ROWS = ("scratch", "lapa", "adaworld", "claw_no_adv", "claw", "claw_play", "oracle")
ROW_TITLES = {
    "scratch": "Scratch", "lapa": "LAPA (VQ latents)", "adaworld": "AdaWorld", "claw_no_adv": "CLAW No-Adv",
    "claw": "CLAW", "claw_play": "CLAW, pretrained on play latents", "oracle": "Oracle (true actions)",
    "claw_unfrozen": "CLAW, backbone fine-tuned too", "oracle_unfrozen": "Oracle, backbone fine-tuned too",
}
# The rows with the full treatment at every preset: `seeds` and `eval_episodes`, and the curve.
PRIMARY_ROWS = ("scratch", "claw", "oracle")
# The rows that may also be fine-tuned with the backbone trained (`--policy.freeze_backbone=false`,
# ACT's lower backbone learning rate), a reported variant beside the paper's frozen encoder.
UNFROZEN_ROWS = ("claw", "oracle")

# Seeds of everything recorded or evaluated, one range per kind so no two kinds share a layout:
# training play from 100,000 (arm) and 200,000 (hand), as claw-demo; the action-free task videos
# from 300,000; the labelled demos from 0 (claw-sim-record's default; a failed demo's seed is
# skipped, so K demos use at most 3 K seeds); evaluation from 5,000 (lerobot-eval --seed: trial i
# of every row on seed 5,000 + i, so the rows are paired), a range the regime was not chosen on
# (docs/log/2026-12-25-table3-headroom.md evaluated on 2,000.. and 3,000..).
PLAY_SEEDS = {"ur5e": 100_000, "hand": 200_000}
VIDEO_SEED = 300_000
DEMO_SEED = 0
EVAL_SEED = 5_000
ATTEMPTS_PER_EPISODE = 3  # claw-sim-record's default --max_attempts is 3 x episodes


@dataclass(frozen=True)
class Table3Preset:
    name: str
    # The LAMs' action-free training video: robot + hand play, as claw-demo.
    play_episodes: int  # per embodiment
    play_steps: int
    # The action-free expert videos of each task (pretraining data) and the labelled demos.
    task_videos: int  # per task
    demo_counts: tuple[int, ...]  # K labelled demos per task; the largest is the table's, all are the curve's
    curve_tasks: tuple[str, ...]  # the tasks that get the K curve (the table itself has every task)
    layout: str  # the family of initial layouts of videos, demos and evaluation (claw_sim.tasks.LAYOUTS)
    # CLAW (and the baselines' LAMs) on the play.
    claw_steps: int
    claw_batch_size: int
    claw_args: tuple[str, ...]
    # ACT.
    pretrain_steps: int
    finetune_steps: int  # every row, Scratch included: the same steps on the demos
    act_batch_size: int
    act_args: tuple[str, ...]
    imagenet_backbone: bool
    # Training seeds (every stage of a row's chain, LAM → pretrain → fine-tune, uses the seed).
    seeds: tuple[int, ...]  # the primary rows (PRIMARY_ROWS)
    baseline_seeds: tuple[int, ...]  # the other rows and the unfrozen variants
    curve_seeds: tuple[int, ...]  # the curve's points below the largest K
    # Evaluation.
    eval_episodes: int  # per task and training seed, primary rows
    baseline_eval_episodes: int  # the other rows: the first of the same evaluation seeds
    eval_batch_size: int
    eval_episode_length: int | None  # None: the task's own
    unfrozen: bool  # also fine-tune UNFROZEN_ROWS with the backbone trained
    claw_num_workers: int = 1
    device: str = "cpu"
    jobs: int = 2

    def with_overrides(self, **kwargs) -> Table3Preset:
        return replace(self, **{k: v for k, v in kwargs.items() if v is not None})

    @property
    def k(self) -> int:
        """The table's number of labelled demos per task (the paper: 20)."""
        return max(self.demo_counts)


PRESETS: dict[str, Table3Preset] = {
    "quick": Table3Preset(
        name="quick", play_episodes=2, play_steps=24, task_videos=2, demo_counts=(1, 2), curve_tasks=("push_duck",),
        layout="wide", claw_steps=4, claw_batch_size=4, claw_args=QUICK_CLAW_ARGS,
        pretrain_steps=4, finetune_steps=4, act_batch_size=4, act_args=TINY_ACT,
        imagenet_backbone=False, seeds=(1000, 1001), baseline_seeds=(1000,), curve_seeds=(1000,),
        eval_episodes=2, baseline_eval_episodes=1, eval_batch_size=1, eval_episode_length=20, unfrozen=True,
    ),
    # The regime chosen with the privileged cloner and confirmed with images
    # (docs/log/2026-12-25-table3-headroom.md): wide layouts, 200 task videos, K = 20, 4,000
    # pretraining steps (1,000 left the image oracle at scratch's level).
    "cpu": Table3Preset(
        name="cpu", play_episodes=20, play_steps=100, task_videos=200, demo_counts=(5, 10, 20),
        curve_tasks=("push_duck",), layout="wide", claw_steps=3000, claw_batch_size=48, claw_args=CPU_CLAW_ARGS,
        pretrain_steps=4000, finetune_steps=1000, act_batch_size=16, act_args=CPU_ACT,
        imagenet_backbone=False, seeds=(1000, 1001, 1002), baseline_seeds=(1000,), curve_seeds=(1000,),
        eval_episodes=100, baseline_eval_episodes=30, eval_batch_size=5, eval_episode_length=None, unfrozen=False,
    ),
    "gpu": Table3Preset(
        name="gpu", play_episodes=200, play_steps=200, task_videos=500, demo_counts=(5, 10, 20),
        curve_tasks=TABLE3_TASKS, layout="wide", claw_steps=30000, claw_batch_size=128,
        claw_args=("--policy.preset=paper",), pretrain_steps=20000, finetune_steps=10000,
        act_batch_size=64, act_args=("--policy.chunk_size=20", "--policy.n_action_steps=20"),
        imagenet_backbone=True, seeds=(1000, 1001, 1002), baseline_seeds=(1000, 1001, 1002),
        curve_seeds=(1000, 1001, 1002), eval_episodes=100, baseline_eval_episodes=100, eval_batch_size=10,
        eval_episode_length=None, unfrozen=True, claw_num_workers=4, device="cuda", jobs=1,
    ),
}


def get_table3_preset(name: str) -> Table3Preset:
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"--preset={name!r} is not a preset; choose one of {sorted(PRESETS)}") from None


def seed_ranges(p: Table3Preset) -> dict[str, range]:
    """The seeds each kind of episode may use (a recorder skips a failed demo's seed, so at most
    ATTEMPTS_PER_EPISODE per episode); `check_disjoint` refuses a preset where two kinds overlap."""
    out = {f"play ({emb})": range(s, s + p.play_episodes) for emb, s in PLAY_SEEDS.items()}
    out["task videos"] = range(VIDEO_SEED, VIDEO_SEED + ATTEMPTS_PER_EPISODE * p.task_videos)
    out["labelled demos"] = range(DEMO_SEED, DEMO_SEED + ATTEMPTS_PER_EPISODE * p.k)
    out["evaluation"] = range(EVAL_SEED, EVAL_SEED + max(p.eval_episodes, p.baseline_eval_episodes))
    return out


def overlapping_seeds(ranges: dict[str, range]) -> list[tuple[str, str, int, int]]:
    """Every pair of kinds whose seed ranges overlap, with the overlap's first and last seed."""
    names, out = list(ranges), []
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            lo, hi = max(ranges[a].start, ranges[b].start), min(ranges[a].stop, ranges[b].stop)
            if lo < hi:
                out.append((a, b, lo, hi - 1))
    return out
