"""Size presets of `claw-paper-eval --table=2` (visual planning): data, the three trainings, claw-plan.

The training sizes and recipe flags are Table 7's per preset (`table7.presets.PRESETS`), so a Table 2
CLAW is trained exactly as a Table 7 one; the baselines add only their `--policy.objective` (and
AdaWorld's stage-2 `--policy.lam_path`). `quick` is the test-suite smoke run (numbers mean nothing),
`cpu` is sized for 2 CPU cores (an estimate, docs/log/2026-12-16-table2-cpu.md), `gpu` uses the paper's
data sizes, model and planner settings (Euler 50, 60 problems per env).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from claw_pipeline.paper_eval.table7.presets import PRESETS as TABLE7_PRESETS
from claw_pipeline.paper_eval.table7.presets import TABLE7_ENVS

# The paper's column order (Table `tab:visual_planning_procgen`).
TABLE2_ENVS = ("crafter", "procgen_jumper", "procgen_climber", "procgen_ninja")
assert set(TABLE2_ENVS) == set(TABLE7_ENVS)
# Rows trained here → the lerobot-train flags that make each one (AdaWorld's stage 2 adds lam_path).
TABLE2_ROWS = {
    "lapo": ("--policy.objective=lapo",),
    "adaworld": ("--policy.objective=adaworld",),
    "claw": ("--policy.objective=claw", "--policy.adversarial=true"),
}
# Training video episode i from seed TRAIN_SEED + i (Table 7's); the lookup set (true actions) from
# LOOKUP_SEED + i; planning problem k from PLAN_SEED + k: three disjoint seed ranges, i.e. other
# Procgen levels and other Crafter worlds than the ones trained on.
TRAIN_SEED = 0
LOOKUP_SEED = 100_000
PLAN_SEED = 500_000


@dataclass(frozen=True)
class Table2Preset:
    name: str
    train_episodes: int  # Procgen training episodes per game (image-only)
    crafter_train_episodes: int
    max_steps: int | None  # frames per recorded episode at most (None: the recorder's)
    lookup_episodes: int  # claw-record-env --mode=lookup episodes per env
    claw_steps: int  # every training (LAPO, AdaWorld stage 1, stage 2, CLAW) runs this many steps
    batch_size: int
    claw_args: tuple[str, ...]  # model size and recipe: Table 7's
    seed: int  # the lerobot-train seed of every row
    problems: int  # claw-plan problems per env and row
    plan_args: tuple[str, ...]  # claw-plan's CEM and sampler flags (its defaults are the paper's)
    device: str = "cpu"
    jobs: int = 2

    def with_overrides(self, **kwargs) -> Table2Preset:
        return replace(self, **{k: v for k, v in kwargs.items() if v is not None})


def _from_table7(name: str, **kwargs) -> Table2Preset:
    t7 = TABLE7_PRESETS[name]
    return Table2Preset(name=name, train_episodes=t7.train_episodes, crafter_train_episodes=t7.crafter_train_episodes,
                        max_steps=t7.max_steps, claw_steps=t7.claw_steps, batch_size=t7.batch_size,
                        claw_args=t7.claw_args, seed=t7.seeds[0], device=t7.device, jobs=t7.jobs, **kwargs)


PRESETS: dict[str, Table2Preset] = {
    # Tiny CEM (8 candidates, horizon 2, 2 CEM and 2 MPC iterations) on 3 problems.
    "quick": _from_table7(
        "quick", lookup_episodes=2, problems=3,
        plan_args=("--num_samples=8", "--num_elites=4", "--horizon=2", "--execute=2", "--iterations=2",
                   "--max_iterations=2", "--policy.sampler=dpmpp_2m", "--num_steps=2"),
    ),
    # The paper's CEM (64 × horizon 5 × 5 iterations, 32 elites, execute 5, ≤ 20 MPC iterations) with
    # a 6-call sampler instead of Euler 50 (dpmpp_2m 5 steps: +0.23 dB vs Euler 50 on the demo
    # checkpoint, docs/log/2026-12-16-fast-sampler.md), 10 problems: one CLAW decision ≈ 4 CPU-s.
    "cpu": _from_table7("cpu", lookup_episodes=10, problems=10, plan_args=("--policy.sampler=dpmpp_2m", "--num_steps=5")),
    # Everything the paper's: CEM defaults, Euler 50, 60 problems (its rates are multiples of 1/60).
    "gpu": _from_table7("gpu", lookup_episodes=50, problems=60, plan_args=("--policy.sampler=euler", "--num_steps=50")),
}


def get_table2_preset(name: str) -> Table2Preset:
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"--preset={name!r} is not a preset; choose one of {sorted(PRESETS)}") from None
