"""Environments `claw-plan` plans in: reset to a seeded start, step with real actions, render 64² frames.

Each adapter builds its env exactly as the recorder that wrote the training data does (Crafter and
Procgen through `claw_sim.benchmarks`' `make_env`, the UR5 tabletop as `claw-sim-record` builds
it), so the frames the planner sees match the training video. `reset(seed)` builds a *fresh* env
from the seed, which makes a start replayable: the problem rollout and the planning run (and the
random baseline) begin from the identical state (tests/test_plan.py checks it per env).

Episode ends: once the game says done (Crafter: death or the length cap; Procgen: death or level
end, after which gym3 auto-resets to the next level, whose frame is not ours) the adapter freezes on
the last frame it saw and ignores further actions; `done` tells the caller.
"""

from __future__ import annotations

import numpy as np

PLAN_ENVS = ("crafter", "procgen_climber", "procgen_jumper", "procgen_ninja", "claw_ur5")
MAX_EPISODE_STEPS = 100_000  # length cap handed to Crafter (planning stops long before)


class PlanEnv:
    """Common interface. `discrete`: actions are an index in range(num_actions) (shape (1,) int64),
    else a float vector in [low, high] of shape (action_dim,)."""

    name: str
    discrete: bool
    num_actions: int = 0
    action_dim: int = 1
    low: float = -1.0
    high: float = 1.0

    def __init__(self) -> None:
        self.done = False
        self.frame: np.ndarray | None = None

    def random_action(self, rng: np.random.Generator) -> np.ndarray:
        if self.discrete:
            return np.array([int(rng.integers(self.num_actions))], np.int64)
        return rng.uniform(self.low, self.high, self.action_dim).astype(np.float32)

    def check_action(self, action: np.ndarray) -> np.ndarray:
        a = np.asarray(action).reshape(-1)
        if self.discrete:
            if a.shape != (1,) or not 0 <= int(a[0]) < self.num_actions:
                raise ValueError(f"{self.name} takes one action index in 0..{self.num_actions - 1}, got {a.tolist()}")
            return a.astype(np.int64)
        if a.shape != (self.action_dim,):
            raise ValueError(f"{self.name} takes {self.action_dim}-d actions, got shape {a.shape}")
        return a.astype(np.float32)

    def reset(self, seed: int) -> np.ndarray:  # (64, 64, 3) uint8
        raise NotImplementedError

    def step(self, action: np.ndarray) -> np.ndarray:
        if not self.done:
            self._step(self.check_action(action))
        return self.frame

    def _step(self, action: np.ndarray) -> None:
        raise NotImplementedError

    def close(self) -> None:
        pass


class CrafterPlanEnv(PlanEnv):
    discrete, num_actions = True, 17

    def __init__(self, name: str = "crafter", **_):
        super().__init__()
        from claw_sim.benchmarks.crafter_expert import CrafterRecorder

        self.name, self._make = name, CrafterRecorder(name).make_env
        self.env = None

    def reset(self, seed: int) -> np.ndarray:
        self.env = self._make(seed, MAX_EPISODE_STEPS)
        self.frame, self.done = np.ascontiguousarray(self.env.reset()), False
        return self.frame

    def _step(self, action):
        obs, _, done, _ = self.env.step(int(action[0]))
        self.frame, self.done = np.ascontiguousarray(obs), bool(done)


class ProcgenPlanEnv(PlanEnv):
    discrete, num_actions = True, 15

    def __init__(self, name: str, **_):
        super().__init__()
        from claw_sim.benchmarks.procgen_random import ProcgenRecorder

        self.name, self._recorder = name, ProcgenRecorder(name)
        self.env = None

    def reset(self, seed: int) -> np.ndarray:
        self.close()
        self.env = self._recorder.make_env(seed)
        _, obs, _ = self.env.observe()
        self.frame, self.done = np.ascontiguousarray(obs["rgb"][0]), False
        return self.frame

    def _step(self, action):
        self.env.act(action.astype(np.int32))
        _, obs, first = self.env.observe()
        if first[0]:  # done: gym3 already shows the next level; keep our last frame
            self.done = True
        else:
            self.frame = np.ascontiguousarray(obs["rgb"][0])

    def close(self) -> None:
        if self.env is not None and hasattr(self.env, "close"):
            self.env.close()
        self.env = None


class TabletopPlanEnv(PlanEnv):
    """`claw_ur5`: the simulated UR5e tabletop, 4-d `[dx, dy, dz, grip]` actions in [-1, 1]."""

    discrete, action_dim = False, 4

    def __init__(self, name: str = "claw_ur5", task: str | None = None, layout: str = "wide", image_size: int = 64):
        super().__init__()
        from claw_sim.env import ClawTabletopEnv

        self.name = name
        self.env = ClawTabletopEnv(task or "push_duck", image_size=image_size, layout=layout)

    def reset(self, seed: int) -> np.ndarray:
        obs, _ = self.env.reset(seed=seed)
        self.frame, self.done = obs["pixels"]["front"].copy(), False
        return self.frame

    def _step(self, action):
        obs, *_ = self.env.step(action)  # the task's success does not end a planning run
        self.frame = obs["pixels"]["front"].copy()

    def close(self) -> None:
        self.env.close()


def make_plan_env(name: str, task: str | None = None, layout: str = "wide") -> PlanEnv:
    if name not in PLAN_ENVS:
        raise ValueError(f"--env={name!r} is not a planning env; choose one of {list(PLAN_ENVS)}")
    if name == "crafter":
        return CrafterPlanEnv(name)
    if name.startswith("procgen_"):
        return ProcgenPlanEnv(name)
    return TabletopPlanEnv(name, task=task, layout=layout)
