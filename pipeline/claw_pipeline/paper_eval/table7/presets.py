"""Size presets of `claw-paper-eval --table=7`: data per benchmark, CLAW training, claw-diagnose.

`quick` is the test-suite smoke run (every stage runs in a few minutes; the numbers mean nothing),
`cpu` is sized for ≤ 60 min on 2 CPU cores (an estimate, docs/log/2026-12-16-table7-cpu.md), `gpu` records the
paper's data sizes (500 Procgen videos per game ≈ 70k frames; ~215 Crafter expert episodes ≈ 62k
frames) and trains the paper-sized model. Every number can be overridden from the command line
(`claw_pipeline.paper_eval.cli.PaperEvalConfig`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

# Table 7's columns, in the paper's order.
TABLE7_ENVS = ("crafter", "procgen_climber", "procgen_jumper", "procgen_ninja")
# Table 7's rows: the policy flags that make each (the only difference between them). The paper's
# Table 7 has the two CLAW rows; LAPO (deterministic FDM) and AdaWorld (diffusion world model on its
# frozen stage-1 β-VAE LAM, `--policy.lam_path`) are the baselines that have a world model to score.
TABLE7_ROWS = {
    "claw": ("--policy.adversarial=true",),
    "claw_no_adv": ("--policy.adversarial=false",),
    "lapo": ("--policy.objective=lapo",),
    "adaworld": ("--policy.objective=adaworld",),
}
# The rows the paper's Table 7 has (their figures are printed beside ours; CLAW vs No-Adv is tested).
TABLE7_PAPER_ROWS = ("claw", "claw_no_adv")
# Rows trained on the preset's `baseline_seeds` instead of its `seeds`.
TABLE7_BASELINE_ROWS = ("lapo", "adaworld")
# Episode i of the training video is played from seed TRAIN_SEED + i, of the held-out video from
# EVAL_SEED + i (claw-record-env --seed): other Procgen levels, other Crafter worlds.
TRAIN_SEED = 0
EVAL_SEED = 900_000


@dataclass(frozen=True)
class Table7Preset:
    name: str
    train_episodes: int  # per env, Procgen (image-only, claw-record-env --mode=train)
    crafter_train_episodes: int  # Crafter expert episodes (greedy_wood; ~290 frames each)
    eval_episodes: int  # held-out episodes per env (all four), recorded from EVAL_SEED
    max_steps: int | None  # frames per episode at most (None: the recorder's, 500 Crafter / 1000 Procgen)
    claw_steps: int
    batch_size: int
    claw_args: tuple[str, ...]
    seeds: tuple[int, ...]  # lerobot-train seeds: every cell is their mean, the spread is across them
    baseline_seeds: tuple[int, ...]  # the same for the LAPO and AdaWorld rows (fewer at cpu: time)
    num_samples: int  # claw-diagnose clips per checkpoint
    device: str = "cpu"
    jobs: int = 2

    def with_overrides(self, **kwargs) -> Table7Preset:
        return replace(self, **{k: v for k, v in kwargs.items() if v is not None})


# claw-demo's CPU recipe (claw_pipeline.demo.presets, docs/reference/model.md "The CPU recipe's options")
# with one change: consecutive frames (frame_stride 1), because Table 7's latents stand for one
# benchmark action each (as claw-plan's benchmark checkpoints, docs/reference/claw-plan.md); the UR5 recipe's
# stride 3 was for 1-2 px of arm motion at 16x16.
_RECIPE = (
    "--policy.frame_stride=1",
    "--policy.lam_tokens=fusion",
    "--policy.lam_latent_norm=batch_l2",
    "--policy.wm_action_conditioning=adaln",
    "--policy.diffusion_target=residual",
    "--policy.prediction=v",
)

PRESETS: dict[str, Table7Preset] = {
    "quick": Table7Preset(
        name="quick", train_episodes=2, crafter_train_episodes=2, eval_episodes=2, max_steps=40,
        claw_steps=20, batch_size=4,
        claw_args=("--policy.preset=small", "--policy.image_size=16", "--policy.lam_dim=32", "--policy.lam_depth=1",
                   "--policy.lam_heads=2", "--policy.wm_dim=32", "--policy.wm_depth=2", "--policy.wm_heads=2",
                   "--policy.num_action_tokens=2", "--policy.num_sampling_steps=4", "--policy.diagnostics_freq=0",
                   *_RECIPE),
        seeds=(1000, 1001), baseline_seeds=(1000,), num_samples=8,
    ),
    "cpu": Table7Preset(
        name="cpu", train_episodes=40, crafter_train_episodes=30, eval_episodes=8, max_steps=None,
        claw_steps=1500, batch_size=16,
        claw_args=("--policy.preset=small", "--policy.image_size=16", "--policy.lam_dim=48", "--policy.lam_depth=2",
                   "--policy.wm_dim=64", "--policy.wm_depth=2", "--policy.num_action_tokens=2",
                   "--policy.optimizer_lr=2e-3", "--policy.optimizer_betas=[0.9,0.99]",
                   "--policy.num_sampling_steps=20", "--policy.diagnostics_freq=0", *_RECIPE),
        seeds=(1000, 1001), baseline_seeds=(1000,), num_samples=64,
    ),
    "gpu": Table7Preset(
        name="gpu", train_episodes=500, crafter_train_episodes=215, eval_episodes=50, max_steps=None,
        claw_steps=100_000, batch_size=128, claw_args=("--policy.preset=paper",),
        seeds=(1000, 1001, 1002), baseline_seeds=(1000, 1001, 1002), num_samples=256, device="cuda", jobs=1,
    ),
}


def get_table7_preset(name: str) -> Table7Preset:
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"--preset={name!r} is not a preset; choose one of {sorted(PRESETS)}") from None
