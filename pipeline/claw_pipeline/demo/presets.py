"""Size presets of the `claw-demo` pipeline: how much data, how many steps, how big the models are.

`cpu` is the default (the README's main job on 2 CPU cores; docs/reference/claw-demo.md lists the
stages, docs/results.md their current times), `quick` is the CI smoke test (≤ 3 min: every stage runs, the numbers are too small to mean
anything), `gpu` is for a user with an accelerator (the paper-sized CLAW, an ImageNet ResNet-18 in ACT, more data and steps).
Every number can be overridden from the command line (see `claw_pipeline.demo.cli.DemoConfig`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from claw_pipeline.common.recipes import CPU_ACT, CPU_CLAW_ARGS, QUICK_CLAW_ARGS, TASK_TITLES, TASKS, TINY_ACT

__all__ = ["TASKS", "TASK_TITLES", "Preset", "PRESETS", "get_preset"]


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
    # generalises there and not on `wide` (experiments/probe_bc_privileged.py).
    layout: str = "table"
    # DataLoader worker processes of the CLAW stage's lerobot-train (`--num_workers`). 0 decodes the
    # clips in the training process; 1 decodes the next batches on another core while this one trains
    # (on 2 cores a third of a CPU CLAW step is LeRobot's data loading, docs/log/2026-12-17-probe-gap-act-width.md, section 12).
    claw_num_workers: int = 0

    def with_overrides(self, **kwargs) -> Preset:
        """A copy with the non-None keyword values replaced."""
        return replace(self, **{k: v for k, v in kwargs.items() if v is not None})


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
        claw_args=QUICK_CLAW_ARGS,
        pretrain_steps=4,
        finetune_steps=4,
        scratch_steps=4,
        act_batch_size=4,
        act_args=TINY_ACT,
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
        eval_episodes=20,  # at least 20 trials per cell
        eval_batch_size=5,
        eval_episode_length=None,
        # CLAW's CPU recipe (claw_pipeline.common.recipes); batch 48 for 3,000 steps with one DataLoader worker: the best action probe
        # for the stage's wall time (docs/log/2026-12-12-model-learning.md,
        # docs/log/2026-12-17-probe-gap-act-width.md sections 10-12,
        # docs/log/2026-12-18-batch48-zonly-decoder.md section 13).
        claw_steps=3000,
        claw_batch_size=48,
        claw_num_workers=1,
        claw_args=CPU_CLAW_ARGS,
        # Enough ACT steps for scratch to learn Push and Push-and-Cover from 20 demos on the table
        # layouts, and no more: the demo's wall time is mostly these stages
        # (docs/log/2026-12-16-act-scratch.md, docs/log/2026-12-22-probe-folds-act-32px.md section 12).
        pretrain_steps=1000,
        finetune_steps=1000,
        scratch_steps=1000,
        act_batch_size=16,
        act_args=CPU_ACT,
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
