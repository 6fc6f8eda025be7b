"""Size presets of `claw-paper-eval --table=1` (latent BC + nearest-neighbour action lookup).

`quick` is the test-suite smoke run (every stage, tiny sizes: the numbers mean nothing), `cpu` is
sized for 2 CPU cores (an estimate, docs/log/2026-12-16-table1-cpu.md), `gpu` records the paper's data
sizes (Crafter ~62k expert frames, OGBench 750 videos, lookup sets of 20 Crafter trajectories and
25 OGBench ones per task) and evaluates over the paper's 200 seeds. The LAMs train with Table 7's
recipe of the same preset (`table7.presets.PRESETS[...].claw_args`), so the two tables' CLAW rows
are the same model. Every number that has a `claw-paper-eval` flag can be overridden.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from claw_pipeline.paper_eval.table7.presets import PRESETS as TABLE7_PRESETS
from claw_sim.benchmarks.lookup_tasks import TASKS

# Table 1's columns (tasks) in the paper's order, and the LAM rows (the flags that make each; the
# Random row has no LAM). AdaWorld's LAM is its stage 1 (the β-VAE LAM trained with the deterministic
# decoder): stage 2 freezes it and only trains the world model, which Table 1 does not use.
TABLE1_TASKS = tuple(TASKS)  # greedy_wood, single_wood, open_drawer, close_drawer, push_button
TABLE1_LAM_ROWS = {"lapo": ("--policy.objective=lapo",), "adaworld": ("--policy.objective=adaworld",),
                   "claw": ("--policy.objective=claw", "--policy.adversarial=true")}
TABLE1_ROWS = ("random", *TABLE1_LAM_ROWS)
# Seeds of the recordings and the evaluation (claw-record-env / claw-lookup-eval --seed): episode i
# from base + i, so training video, BC expert video, lookup sets and evaluation never share a world.
LAM_SEED, LOOKUP_SEED, EXPERT_SEED, EVAL_SEED = 0, 100_000, 200_000, 500_000


@dataclass(frozen=True)
class Table1Preset:
    name: str
    crafter_train_episodes: int  # LAM training video: Crafter greedy-wood expert episodes (image-only)
    train_episodes: int  # LAM training video: OGBench Scene oracle episodes (`--task=any`)
    expert_episodes: dict  # BC expert video per task (greedy_wood reuses the Crafter LAM video)
    lookup_episodes: dict  # lookup set per env: Crafter one set (paper: 20), OGBench per task (paper: 25)
    eval_episodes: int  # per task and row (paper: 200 seeds)
    record_max_steps: int | None  # frames per recorded episode at most (None: the recorder's)
    eval_max_steps: dict  # step cap per evaluated episode, per env
    render: str  # ogbench_scene render setting of every recording and evaluation
    claw_steps: int  # LAM (+ world model) training steps
    batch_size: int
    claw_args: tuple[str, ...]
    bc_steps: int
    bc_batch_size: int
    bc_args: tuple[str, ...]
    seeds: tuple[int, ...]  # lerobot-train seeds of the LAM and the BC policy: cells are their mean
    device: str = "cpu"
    jobs: int = 2

    def with_overrides(self, **kwargs) -> Table1Preset:
        return replace(self, **{k: v for k, v in kwargs.items() if v is not None})


_OFFLINE = ("--policy.pretrained_backbone_weights=null",)  # no machine here can download ImageNet weights

PRESETS: dict[str, Table1Preset] = {
    "quick": Table1Preset(
        name="quick", crafter_train_episodes=2, train_episodes=2,
        expert_episodes={"single_wood": 4, "open_drawer": 2, "close_drawer": 2, "push_button": 2},
        lookup_episodes={"crafter": 2, "ogbench_scene": 2}, eval_episodes=2, record_max_steps=40,
        eval_max_steps={"crafter": 60, "ogbench_scene": 30}, render="flat",
        claw_steps=20, batch_size=4, claw_args=TABLE7_PRESETS["quick"].claw_args,
        bc_steps=10, bc_batch_size=4, bc_args=_OFFLINE, seeds=(1000,),
    ),
    "cpu": Table1Preset(
        name="cpu", crafter_train_episodes=30, train_episodes=150,
        expert_episodes={"single_wood": 60, "open_drawer": 30, "close_drawer": 30, "push_button": 30},
        lookup_episodes={"crafter": 20, "ogbench_scene": 25}, eval_episodes=10, record_max_steps=None,
        eval_max_steps={"crafter": 300, "ogbench_scene": 60}, render="flat",
        claw_steps=1000, batch_size=16, claw_args=TABLE7_PRESETS["cpu"].claw_args,
        bc_steps=200, bc_batch_size=32, bc_args=(*_OFFLINE, "--policy.image_size=32"), seeds=(1000, 1001),
    ),
    "gpu": Table1Preset(
        name="gpu", crafter_train_episodes=215, train_episodes=750,
        expert_episodes={"single_wood": 500, "open_drawer": 200, "close_drawer": 200, "push_button": 200},
        lookup_episodes={"crafter": 20, "ogbench_scene": 25}, eval_episodes=200, record_max_steps=None,
        eval_max_steps={"crafter": 500, "ogbench_scene": 1001}, render="fast",
        claw_steps=100_000, batch_size=128, claw_args=TABLE7_PRESETS["gpu"].claw_args,
        bc_steps=50_000, bc_batch_size=32, bc_args=_OFFLINE, seeds=(1000, 1001, 1002), device="cuda", jobs=1,
    ),
}


def get_table1_preset(name: str) -> Table1Preset:
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"--preset={name!r} is not a preset; choose one of {sorted(PRESETS)}") from None
