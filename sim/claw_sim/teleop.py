"""A scripted teleoperator: waypoints in end-effector space, closed on the object poses, with
human-like noise (smoothed jitter, per-episode speed, waypoint offsets) and pauses. Seeded.

It drives the env only through its public action space, reading the privileged object poses that a
human operator would see; the same script drives both embodiments. `PlayOperator` wanders through
task-free behaviours (reach, push, grasp-and-move) for pretraining data.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from claw_sim.env import MAX_DELTA, ClawTabletopEnv
from claw_sim.tasks import CUP_RADIUS, DUCK_HALF_EXTENT, KNOB_CENTER_Z, OBJECT_BOUNDS, TARGET_HALF

OPEN, CLOSED = -1.0, 1.0
HOVER_Z = 0.2
PUSH_Z = 0.025
CARRY_Z = 0.22  # pinch height that lifts the cup rim clear of the duck


@dataclass
class Waypoint:
    pos: np.ndarray
    grip: float
    tol: float = 0.012
    hold: int = 0  # extra steps to wait once reached (e.g. for the fingers to close)
    speed: float = 1.0  # fraction of the operator's speed (slower while carrying the cup)


class _Operator:
    """Moves the end-effector through a queue of waypoints produced by `plan()` generators."""

    def __init__(self, env: ClawTabletopEnv, seed: int, noise: float = 0.15, pause_prob: float = 0.02):
        self.env = env
        self.rng = np.random.default_rng(seed)
        self.noise = noise
        self.pause_prob = pause_prob
        self.speed = self.rng.uniform(0.55, 0.9)
        self._jitter = np.zeros(3)
        self._pause = 0
        self._grip = OPEN
        self._plan = iter(())
        self._wp: Waypoint | None = None
        self._hold = 0
        self.finished = False

    def _move(self, wp: Waypoint) -> tuple[np.ndarray, bool]:
        err = wp.pos - self.env.ee_pos
        dist = float(np.linalg.norm(err))
        step = err / MAX_DELTA
        norm = float(np.linalg.norm(step))
        speed = self.speed * wp.speed
        if norm > speed:
            step *= speed / norm
        self._jitter = 0.7 * self._jitter + 0.3 * self.rng.normal(0.0, self.noise, 3)
        scale = min(1.0, dist / 0.03)  # no jitter when settling on a waypoint
        return np.clip(step + scale * self._jitter, -1, 1), dist <= wp.tol

    def _act(self, move: np.ndarray, grip: float) -> np.ndarray:
        if self._pause > 0:
            self._pause -= 1
            return np.array([0.0, 0.0, 0.0, self._grip], np.float32)
        if self.rng.random() < self.pause_prob:
            self._pause = int(self.rng.integers(2, 6))
        self._grip = grip
        return np.array([*move, grip], np.float32)

    def offset(self, scale: float = 0.004) -> np.ndarray:
        return self.rng.normal(0.0, scale, 3) * np.array([1, 1, 0.3])

    def act(self) -> np.ndarray:
        """The next action in [-1, 1]^4 (`self.finished` once the plan is exhausted)."""
        while True:
            if self._wp is None:
                self._wp = next(self._plan, None)
                if self._wp is None:
                    self.finished = True
                    return np.array([0.0, 0.0, 0.0, self._grip], np.float32)
                self._hold = self._wp.hold
            move, reached = self._move(self._wp)
            if not reached:
                return self._act(move, self._wp.grip)
            if self._hold > 0:
                self._hold -= 1
                return self._act(np.zeros(3), self._wp.grip)
            self._wp = None

    # -- behaviours: generators of waypoints, re-reading the scene whenever they are resumed --

    def _push(self, obj: str = "duck", goal=None, attempts: int = 6):
        """Pushes `obj` (duck or cup) towards `goal` (xy; default: the target square's centre)."""
        env = self.env
        radius = DUCK_HALF_EXTENT if obj == "duck" else CUP_RADIUS + 0.004
        position = (lambda: env.duck_pos) if obj == "duck" else (lambda: env.cup_pos)
        target = env.target_pos if goal is None else np.asarray(goal)
        for _ in range(attempts):  # re-approach if the object slid off the line
            here = position()
            if np.all(np.abs(here[:2] - target) < TARGET_HALF * 0.5):
                break
            d = (target - here[:2]) / max(np.linalg.norm(target - here[:2]), 1e-6)
            behind = here[:2] - d * (radius + 0.035)
            yield Waypoint(np.array([*behind, HOVER_Z * 0.5]) + self.offset(), CLOSED, tol=0.02)
            yield Waypoint(np.array([*behind, PUSH_Z]), CLOSED, tol=0.01)
            # Push in short legs along the current object-to-target line, so the push steers.
            for _ in range(12):
                here = position()
                to_go = target - here[:2]
                if np.linalg.norm(to_go) < 0.012 or np.all(np.abs(to_go) < TARGET_HALF * 0.4):
                    break
                d = to_go / np.linalg.norm(to_go)
                contact = here[:2] - d * (radius + 0.012)
                rel = env.ee_pos[:2] - contact
                if np.linalg.norm(rel - np.dot(rel, d) * d) > 0.025:
                    break  # off the line: lift and re-approach from behind
                leg = contact + d * min(0.04, np.linalg.norm(to_go))
                yield Waypoint(np.array([*leg, PUSH_Z]), CLOSED, tol=0.012)
            ee = env.ee_pos
            yield Waypoint(np.array([ee[0], ee[1], HOVER_Z * 0.5]), CLOSED, tol=0.02)

    def _grasp_cup(self, attempts: int = 3):
        env = self.env
        for _ in range(attempts):  # retry the grasp if the cup slipped
            cup = env.cup_pos
            knob = np.array([cup[0], cup[1], cup[2] + KNOB_CENTER_Z])
            yield Waypoint(knob + np.array([0, 0, 0.1]) + self.offset(), OPEN, tol=0.02)
            cup = env.cup_pos
            knob = np.array([cup[0], cup[1], cup[2] + KNOB_CENTER_Z])
            yield Waypoint(knob + np.array([0, 0, 0.035]), OPEN, tol=0.008)
            yield Waypoint(knob - np.array([0, 0, 0.003]), OPEN, tol=0.006)
            yield Waypoint(knob - np.array([0, 0, 0.003]), CLOSED, tol=0.02, hold=6)
            yield Waypoint(np.array([knob[0], knob[1], CARRY_Z]), CLOSED, tol=0.02)
            if env.cup_held() and env.cup_pos[2] > 0.05:
                return

    def _place_cup(self, where_fn):
        """Carries the held cup above `where_fn()` (xy), lowers it and lets go. Aims the cup, not the
        gripper: a knob grasped off-centre leaves the cup hanging off the gripper's axis."""

        def aim() -> np.ndarray:
            return np.asarray(where_fn()) - (self.env.cup_pos[:2] - self.env.ee_pos[:2])

        xy = aim()
        yield Waypoint(np.array([xy[0], xy[1], CARRY_Z]) + self.offset(), CLOSED, tol=0.015, speed=0.6)
        xy = aim()
        yield Waypoint(np.array([xy[0], xy[1], CARRY_Z]), CLOSED, tol=0.006, speed=0.6)
        xy = aim()
        yield Waypoint(np.array([xy[0], xy[1], CARRY_Z]), CLOSED, tol=0.006, speed=0.6)
        yield Waypoint(np.array([xy[0], xy[1], KNOB_CENTER_Z + 0.01]), CLOSED, tol=0.01, speed=0.6)
        yield Waypoint(np.array([xy[0], xy[1], KNOB_CENTER_Z + 0.004]), OPEN, tol=0.02, hold=5)

    def _retreat(self):
        ee = self.env.ee_pos
        yield Waypoint(np.array([ee[0], ee[1], HOVER_Z]), OPEN, tol=0.02)


class ScriptedTeleop(_Operator):
    """Solves `env`'s task (push, cover, or both) from the current state; call `act()` every step."""

    def __init__(self, env: ClawTabletopEnv, seed: int, **kwargs):
        super().__init__(env, seed, **kwargs)
        self._plan = self._chain(env.task_name)

    def _chain(self, task: str):
        if task in ("push_duck", "push_and_cover_duck"):
            yield from self._push("duck")
        if task in ("cover_duck", "push_and_cover_duck"):
            yield from self._grasp_cup()
            yield from self._place_cup(lambda: self.env.duck_pos[:2])
        yield from self._retreat()


class PlayOperator(_Operator):
    """Task-free play: reaching, pushing the duck or the cup somewhere, picking the cup up and
    putting it down elsewhere (sometimes over the duck), opening and closing the gripper."""

    def __init__(self, env: ClawTabletopEnv, seed: int, **kwargs):
        super().__init__(env, seed, **kwargs)
        self._plan = self._wander()

    def _random_xy(self) -> np.ndarray:
        return self.rng.uniform(OBJECT_BOUNDS[0] + 0.02, OBJECT_BOUNDS[1] - 0.02)

    def _wander(self):
        while True:
            kind = self.rng.choice(["reach", "push_duck", "push_cup", "move_cup", "cover"], p=[0.3, 0.25, 0.15, 0.2, 0.1])
            if kind == "reach":
                for _ in range(int(self.rng.integers(1, 4))):
                    z = self.rng.uniform(PUSH_Z + 0.04, 0.3)
                    yield Waypoint(np.array([*self._random_xy(), z]), float(self.rng.choice([OPEN, CLOSED])), tol=0.03)
            elif kind in ("push_duck", "push_cup"):
                yield from self._push(kind.split("_")[1], goal=self._random_xy(), attempts=2)
            else:
                yield from self._grasp_cup(attempts=1)
                if kind == "cover":
                    yield from self._place_cup(lambda: self.env.duck_pos[:2])
                else:
                    spot = self._random_xy()
                    yield from self._place_cup(lambda: spot)  # noqa: B023  (called within this iteration)
                yield from self._retreat()


def run_episode(env: ClawTabletopEnv, seed: int, max_steps: int | None = None, on_step=None) -> dict:
    """One scripted demo from `env.reset(seed=seed)`; `on_step(obs, action)` sees every transition's
    observation *before* the action. Stops once the task is done and the operator has retreated."""
    obs, info = env.reset(seed=seed)
    operator = ScriptedTeleop(env, seed=seed)
    limit = max_steps or env.spec_task.max_episode_steps
    steps = 0
    for steps in range(1, limit + 1):  # noqa: B007  (the count is read after the loop)
        action = operator.act()
        if on_step is not None:
            on_step(obs, action)
        obs, _, _, _, info = env.step(action)
        if info["is_success"] and operator.finished:
            break
    return {"seed": seed, "steps": steps, "score": int(info["score"]), "success": bool(info["is_success"])}


def run_play(env: ClawTabletopEnv, seed: int, steps: int, on_step=None) -> dict:
    """`steps` transitions of task-free play from `env.reset(seed=seed)`; `on_step(obs, action)` as above."""
    obs, _ = env.reset(seed=seed)
    operator = PlayOperator(env, seed=seed)
    for _ in range(steps):
        action = operator.act()
        if on_step is not None:
            on_step(obs, action)
        obs, *_ = env.step(action)
    return {"seed": seed, "steps": steps}
