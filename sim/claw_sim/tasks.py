"""The three tasks of the paper's real-robot experiment (Table 3), their staged score and their
per-seed initial layouts. Pure numpy: the predicates take a `SceneState`, so they can be tested on
constructed states without MuJoCo.

Score (as in the paper): Push Duck and Cover Duck are 0 or 1; Push-and-Cover Duck is 0-3, one point
each for (1) duck in the target region, (2) cup grasped, (3) cup over the duck. Stages are counted
in order and, once reached, stay counted (a stage only counts after the one before it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Object geometry (metres): a ~9 cm rubber duck and a cup whose inner radius leaves ~1.5 cm of play
# around it; the duck's origin is the centre of its footprint, the cup's the centre of its rim.
DUCK_SCALE = 1.4
DUCK_HALF_EXTENT = 0.031 * DUCK_SCALE
DUCK_HEIGHT = 0.051 * DUCK_SCALE
CUP_RADIUS = 0.064  # wall centre line
CUP_WALL_HEIGHT = 0.085
CUP_TOP = 0.006
KNOB_RADIUS = 0.012
KNOB_HALF_HEIGHT = 0.016
KNOB_CENTER_Z = CUP_WALL_HEIGHT + CUP_TOP + KNOB_HALF_HEIGHT  # in the cup frame
TARGET_HALF = 0.06
TABLE_TOP_Z = 0.0

# Where objects may be placed at reset (x forward from the arm base, y to its left), metres.
OBJECT_BOUNDS = np.array([[0.3, -0.24], [0.58, 0.24]])
COVER_TOLERANCE = CUP_RADIUS - 0.006 - DUCK_HALF_EXTENT + 0.01  # cup axis to duck centre, horizontal
CUP_RESTING_Z = 0.02  # cup rim at most this high: it sits on the table (or on the duck's base)
LIFTED_Z = 0.01  # cup rim this high above the table while held = grasped


@dataclass(frozen=True)
class TaskSpec:
    name: str
    instruction: str
    stages: tuple[str, ...]
    max_episode_steps: int


TASKS: dict[str, TaskSpec] = {
    "push_duck": TaskSpec(
        "push_duck", "push the duck into the green square", ("duck_in_target",), 150
    ),
    "cover_duck": TaskSpec(
        "cover_duck", "pick up the cup and put it over the duck", ("cup_over_duck",), 150
    ),
    "push_and_cover_duck": TaskSpec(
        "push_and_cover_duck",
        "push the duck into the green square, then pick up the cup and put it over the duck",
        ("duck_in_target", "cup_grasped", "cup_over_duck"),
        300,
    ),
}

# Gymnasium ids, one per task (registered in claw_sim.env_config).
GYM_IDS = {
    "push_duck": "claw_sim/PushDuck-v0",
    "cover_duck": "claw_sim/CoverDuck-v0",
    "push_and_cover_duck": "claw_sim/PushAndCoverDuck-v0",
}


def get_task(name: str) -> TaskSpec:
    if name not in TASKS:
        raise ValueError(f"task={name!r} is not a claw_sim task; choose one of {sorted(TASKS)}")
    return TASKS[name]


@dataclass
class SceneState:
    """What the scorer needs, in world coordinates (z = 0 is the table top)."""

    duck_pos: np.ndarray  # (3,) footprint centre
    cup_pos: np.ndarray  # (3,) rim centre
    cup_up_z: float  # z component of the cup's axis (1 = upright, -1 = opening up)
    target_pos: np.ndarray  # (2,) centre of the green square
    cup_held: bool  # both fingers touch the cup


def duck_in_target(s: SceneState) -> bool:
    offset = np.abs(np.asarray(s.duck_pos[:2]) - np.asarray(s.target_pos[:2]))
    return bool(np.all(offset <= TARGET_HALF) and s.duck_pos[2] < 0.03)


def cup_grasped(s: SceneState) -> bool:
    return bool(s.cup_held and s.cup_pos[2] > LIFTED_Z)


def cup_over_duck(s: SceneState) -> bool:
    horizontal = float(np.linalg.norm(np.asarray(s.cup_pos[:2]) - np.asarray(s.duck_pos[:2])))
    duck_on_table = s.duck_pos[2] < 0.03
    return bool(horizontal <= COVER_TOLERANCE and s.cup_pos[2] <= CUP_RESTING_Z and s.cup_up_z > 0.9 and duck_on_table)


PREDICATES = {"duck_in_target": duck_in_target, "cup_grasped": cup_grasped, "cup_over_duck": cup_over_duck}


class StageTracker:
    """Counts a task's stages in order; a reached stage stays reached."""

    def __init__(self, task: TaskSpec):
        self.task = task
        self.reached = [False] * len(task.stages)

    def reset(self) -> None:
        self.reached = [False] * len(self.task.stages)

    @property
    def score(self) -> int:
        return sum(self.reached)

    @property
    def done(self) -> bool:
        return all(self.reached)

    def update(self, state: SceneState) -> int:
        """Checks the next unreached stage(s) against `state`; returns how many were newly reached."""
        before = self.score
        for i, stage in enumerate(self.task.stages):
            if self.reached[i]:
                continue
            if not PREDICATES[stage](state):
                break
            self.reached[i] = True
        return self.score - before


def _inside(p: np.ndarray, margin: float = 0.0) -> bool:
    return bool(np.all(p >= OBJECT_BOUNDS[0] + margin) and np.all(p <= OBJECT_BOUNDS[1] - margin))


def _point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = float(np.clip(np.dot(p - a, ab) / max(np.dot(ab, ab), 1e-9), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * ab)))


# Layout families (`--env.layout` / `claw-sim-record --layout`). "wide": the duck anywhere in the
# object bounds with the target 12-20 cm away in any direction. "table": one tabletop set-up with
# jitter, like a real robot's task: the duck in an 8 x 8 cm patch on the right of the workspace, the
# target 12-16 cm further from the base (heading within +-20 deg), the cup in an 8 x 8 cm patch on
# the left, every heading of the duck. docs/log/2026-12-16-act-scratch.md ("The layouts decided it") says why: with
# the object poses *given*, cloning 20 demos reaches 0.1 on held-out wide layouts (it needs ~100-200
# demos), while 20 demos cover the table family.
LAYOUTS = ("wide", "table")
_TABLE_DUCK = np.array([[0.33, -0.12], [0.41, -0.04]])
_TABLE_CUP = np.array([[0.40, 0.14], [0.48, 0.22]])


def sample_layout(task: str, rng: np.random.Generator, layout: str = "wide") -> dict[str, np.ndarray]:
    """Initial xy of the duck, cup and target plus the duck's yaw, by rejection sampling.

    Every task uses the same scene; objects a task does not need stay clear of the ones it does
    (the target 12-20 cm from the duck; the cup at least 16 cm from the duck and off the push path).
    `layout` picks the family (LAYOUTS); the seed fixes the draw within it.
    """
    get_task(task)
    if layout not in LAYOUTS:
        raise ValueError(f"layout={layout!r} is not a claw_ur5 layout; choose one of {list(LAYOUTS)}")
    table = layout == "table"
    uniform = lambda: rng.uniform(OBJECT_BOUNDS[0], OBJECT_BOUNDS[1])  # noqa: E731
    for _ in range(10_000):
        duck = rng.uniform(_TABLE_DUCK[0], _TABLE_DUCK[1]) if table else uniform()
        if not _inside(duck, 0.03):
            continue
        if table:
            angle = rng.uniform(-np.pi / 9, np.pi / 9)
            target = duck + rng.uniform(0.12, 0.16) * np.array([np.cos(angle), np.sin(angle)])
        else:
            angle = rng.uniform(-np.pi, np.pi)
            target = duck + rng.uniform(0.12, 0.2) * np.array([np.cos(angle), np.sin(angle)])
        if not _inside(target, 0.0):
            continue
        cup = rng.uniform(_TABLE_CUP[0], _TABLE_CUP[1]) if table else uniform()
        clear_of_push = _point_segment_distance(cup, duck, target) > CUP_RADIUS + DUCK_HALF_EXTENT + 0.06
        far_from_target = np.linalg.norm(cup - target) > CUP_RADIUS + TARGET_HALF + 0.02
        if task == "cover_duck":
            clear_of_push = np.linalg.norm(cup - duck) > 0.18
        if clear_of_push and far_from_target and np.linalg.norm(cup - duck) > 0.16:
            return {"duck": duck, "cup": cup, "target": target, "duck_yaw": np.array(rng.uniform(-np.pi, np.pi))}
    raise RuntimeError(f"could not sample a {layout!r} layout; OBJECT_BOUNDS too small")


__all__ = [
    "TASKS", "GYM_IDS", "TaskSpec", "SceneState", "StageTracker", "get_task", "sample_layout", "LAYOUTS",
    "duck_in_target", "cup_grasped", "cup_over_duck", "DUCK_HEIGHT",
]
