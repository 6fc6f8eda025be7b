"""Size presets of the `claw-demo` pipeline: how much data, how many steps, how big the models are.

`cpu` is the default (the README's main job: ≈ 25-30 min on 2 cores; docs/walkthrough.md has the stage
times), `quick` is the CI smoke test (≤ 3 min: every stage runs, the numbers are too small to mean
anything), `gpu` is for a user with an accelerator (the paper-sized CLAW, an ImageNet ResNet-18 in ACT, more data and steps).
Every number can be overridden from the command line (see `claw_pipeline.demo.DemoConfig`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

TASKS = ("push_duck", "cover_duck", "push_and_cover_duck")
TASK_TITLES = {"push_duck": "Push", "cover_duck": "Cover", "push_and_cover_duck": "Push-Cover"}


@dataclass(frozen=True)
class Preset:
    """One consistent set of sizes for every stage (steps are optimiser steps of lerobot-train)."""

    name: str
    # Data.
    play_episodes: int  # per embodiment (robot arm and the second "hand" embodiment)
    play_steps: int  # frames per play episode (10 Hz)
    demo_episodes: int  # teleoperated demos per task (the paper: 20)
    eval_episodes: int  # lerobot-eval trials per task and policy (the paper: 10; issue 11: >= 20)
    eval_batch_size: int
    eval_episode_length: int | None  # env steps per trial; None = the task's default (150/150/300)
    # CLAW world model + LAM.
    claw_steps: int
    claw_batch_size: int
    claw_args: tuple[str, ...]
    # claw_act (ACT on latents, then on the demos).
    pretrain_steps: int
    finetune_steps: int
    scratch_steps: int
    act_batch_size: int
    act_args: tuple[str, ...]
    # Visualisation.
    viz_horizon: int
    viz_sampling_steps: int | None
    device: str = "cpu"
    jobs: int = 1  # stages run at once (their inputs permitting)
    extra_record_args: tuple[str, ...] = field(default_factory=tuple)
    # Held-out UR5e play recorded *with* its actions, for claw-diagnose's action probe only (never
    # trained on); 0 = no probe stages, else at least 2 (the probe holds out the last quarter).
    probe_play_episodes: int = 16
    # The family of initial layouts of the teleop demos and of every evaluation (claw_sim.tasks.LAYOUTS:
    # `wide` or `table`). Play (training and held-out probe play) is always recorded on `wide`, the
    # layouts the CLAW results were measured on. `table` because behaviour cloning from 20 demos
    # generalises there and not on `wide` (bench/probe_bc_privileged.py).
    layout: str = "table"
    # DataLoader worker processes of the CLAW stage's lerobot-train (`--num_workers`). 0 decodes the
    # clips in the training process; 1 decodes the next batches on another core while this one trains
    # (on 2 cores a third of a CPU CLAW step is LeRobot's data loading, docs/log-2026-12-17.md, section 12).
    claw_num_workers: int = 0

    def with_overrides(self, **kwargs) -> Preset:
        """A copy with the non-None keyword values replaced."""
        return replace(self, **{k: v for k, v in kwargs.items() if v is not None})


# ACT shrunk so that a step costs tens of milliseconds on a CPU core: one encoder/VAE layer, width
# 64, chunks of 10. ResNet-18 stays (LeRobot's ACT only takes resnet backbones); that is most of the
# parameters, and fine-tuning freezes it anyway.
_TINY_ACT = (
    "--policy.dim_model=64",
    "--policy.dim_feedforward=128",
    "--policy.n_heads=4",
    "--policy.n_encoder_layers=1",
    "--policy.n_decoder_layers=1",
    "--policy.n_vae_encoder_layers=1",
    "--policy.chunk_size=10",
    "--policy.n_action_steps=10",
)

# The cpu preset's ACT: the tiny one cut after ResNet-18's layer2 (an 8x8 map at 64 px) and twice as
# wide (128, feed-forward 512). docs/claw_act.md, "What made scratch learn": the width took Cover
# from 0.10 to 0.55 on held-out seeds; in claw-demo its ACT stages take 20-30 % longer than at 64.
# Channels-last images make this cut backbone's train step ~10 % cheaper on a CPU (docs/claw_act.md,
# "Speed"; with the full ResNet-18 they cost 25-40 %, hence not claw_act's default). The backbone sees
# the 64-px frames resized to 32 px (a 4x4 map): its train step costs 0.43x, the demo's ACT stages
# 0.5-0.8x, and scratch learns as at 64 px over three seeds (docs/claw_act.md, "A 32-px backbone
# input"); datasets and env stay at 64.
_CPU_ACT = (
    "--policy.dim_model=128",
    "--policy.dim_feedforward=512",
    *(a for a in _TINY_ACT if not a.startswith(("--policy.dim_model=", "--policy.dim_feedforward="))),
    "--policy.backbone_layer=layer2",
    "--policy.channels_last=true",
    "--policy.backbone_image_size=32",
)

# The options of docs/model.md, "Latents that carry the action" (each a flag whose default is the
# paper's): what made the latents carry motion and steer the world model at CPU scale.
_LATENT_ACTION_RECIPE = (
    "--policy.frame_stride=3",
    "--policy.lam_tokens=fusion",
    "--policy.lam_latent_norm=batch_l2",
    "--policy.wm_action_conditioning=adaln",
    "--policy.diffusion_target=residual",
    "--policy.prediction=v",
    "--policy.lam_shift=2",
)

PRESETS: dict[str, Preset] = {
    "quick": Preset(
        name="quick",
        play_episodes=2,
        play_steps=24,
        demo_episodes=2,
        eval_episodes=2,
        eval_batch_size=2,
        eval_episode_length=30,
        claw_steps=4,
        claw_batch_size=4,
        claw_num_workers=1,  # the cpu preset's data path, so CI runs it
        # The small preset shrunk further: the point is that every stage runs, not what it learns.
        claw_args=("--policy.preset=small", "--policy.lam_dim=32", "--policy.lam_depth=1", "--policy.lam_heads=2",
                   "--policy.wm_dim=32", "--policy.wm_depth=2", "--policy.wm_heads=2", "--policy.num_sampling_steps=4",
                   "--policy.diagnostics_freq=0", *_LATENT_ACTION_RECIPE, "--policy.lam_shift_start_step=2"),
        pretrain_steps=4,
        finetune_steps=4,
        scratch_steps=4,
        act_batch_size=4,
        act_args=_TINY_ACT,
        viz_horizon=4,
        viz_sampling_steps=4,
        # Child start-up (imports) dominates these tiny stages; two at once use both cores.
        jobs=2,
        probe_play_episodes=2,
        layout="table",
    ),
    "cpu": Preset(
        name="cpu",
        play_episodes=20,
        play_steps=100,
        demo_episodes=20,
        eval_episodes=20,  # issue 11: >= 20 trials per cell
        eval_batch_size=5,
        eval_episode_length=None,
        # The small preset shrunk to 16x16 frames, two action tokens per sample and a short-run
        # optimiser (docs/model.md, "Learning at CPU scale"), plus the CPU recipe of docs/model.md,
        # "Latents that carry the action": pairs 3 frames apart (1-2 px of arm motion at 16x16), fused
        # LAM tokens, batch-standardised latents, adaLN z-conditioning, the residual target and
        # v-prediction, and from step 500 a LAM that sees each clip randomly shifted by up to 2 px
        # (the motion survives, the arm's place does not). Each is a flag whose default is the
        # paper's; the table there says what each one bought on held-out play. Batch 32 (now 48) for
        # 3,000 steps: at 2,500 (the 80,000 clips of 5,000 steps at 16) the action probe is higher than at
        # batch 16 on each of five paired lerobot-train seeds, 0.445 ± 0.019 against 0.408 ± 0.025,
        # and the stage takes a fifth less wall; 500 more steps give 0.467 ± 0.036 on the same seeds
        # (four of five higher) at about the old batch-16 stage's wall, and on three probe-script
        # seeds the adversary then leaks less than No-Adv on every seed (docs/log-2026-12-17.md,
        # sections 10-11). One DataLoader worker decodes the clips beside the step: the same action
        # probe (0.469 ± 0.012 over five more seeds) in 500 s of lerobot-train alone instead of 693 s;
        # 4,000 steps in that time were lower on each of three seeds, batch 48 at 3,000 steps higher
        # on each (0.490 ± 0.010 against 0.467 ± 0.010 on the same seeds) in 575 s alone (section 12).
        claw_steps=3000,
        claw_batch_size=48,
        claw_num_workers=1,
        claw_args=("--policy.preset=small", "--policy.image_size=16", "--policy.lam_dim=48", "--policy.lam_depth=2",
                   "--policy.wm_dim=64", "--policy.wm_depth=2", "--policy.num_action_tokens=2",
                   "--policy.optimizer_lr=2e-3", "--policy.optimizer_betas=[0.9,0.99]",
                   "--policy.num_sampling_steps=20", *_LATENT_ACTION_RECIPE,
                   # The LAM's view is shifted from step 500 on (24,000 clips at batch 48), once the
                   # world model uses z at all (docs/model.md: at batch 16 from step 1000, 0.45 ± 0.02
                   # action R² over 3 seeds; 0.42 ± 0.03 from step 1500; 0.40 from step 500).
                   "--policy.lam_shift_start_step=500"),
        # docs/claw_act.md, "What made scratch learn": on the table layouts the tiny ACT cut after
        # ResNet layer2 (an 8x8 map, 814 K parameters) learns Push and Push-and-Cover from 20 demos in
        # 2000 steps (0.70 / 0.60 on held-out seeds); 300 steps of the layer4 ACT learned nothing.
        # With the 32-px backbone input 1000 steps (every row the same) keep scratch on its targets over
        # three seeds (Push 0.65 against 0.67 at 2000, Cover 0.43 against 0.55) and bring make demo
        # under issue 10's 30 min on a 2-core EPYC (docs/log-2026-12-22.md, section 12).
        pretrain_steps=1000,
        finetune_steps=1000,
        scratch_steps=1000,
        act_batch_size=16,
        act_args=_CPU_ACT,
        viz_horizon=8,
        viz_sampling_steps=None,
        jobs=2,
        probe_play_episodes=16,
        layout="table",
    ),
    "gpu": Preset(
        name="gpu",
        play_episodes=200,
        play_steps=200,
        demo_episodes=20,
        eval_episodes=20,
        eval_batch_size=10,
        eval_episode_length=None,
        claw_steps=30000,
        claw_batch_size=128,
        claw_args=("--policy.preset=paper",),
        pretrain_steps=20000,
        finetune_steps=10000,
        scratch_steps=10000,
        act_batch_size=64,
        act_args=("--policy.chunk_size=20", "--policy.n_action_steps=20"),
        viz_horizon=16,
        viz_sampling_steps=None,
        device="cuda",
        probe_play_episodes=32,
        layout="table",
    ),
}


def get_preset(name: str) -> Preset:
    """The preset called `name`, or a ValueError that lists the valid names."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"--preset={name!r} is not a preset; choose one of {sorted(PRESETS)}") from None
