"""The tasks of the paper's Table 1 as environments `claw-lookup-eval` plays: reset from a seed,
step with real actions, frames as the recorders store them (64² uint8), the paper's metrics.

Crafter (`greedy_wood`, `single_wood`): the env `claw-record-env --env=crafter` builds
(`CrafterRecorder.make_env`); wood is Crafter's `achievements['collect_wood']` count, as the
recorder counts it. The paper's reward edits (supplement "Crafter Environment and Reward") define
what its PPO expert maximised: Single Wood rewards only the first wood, so its episode ends there
(the recorder's `single_wood` too) and success = one wood; Greedy Wood rewards every wood, so the
episode runs to the step cap or death and scores success = at least one wood and the wood count.
OGBench Scene (`open_drawer`, `close_drawer`, `push_button`): the scene `claw-record-env
--env=ogbench_scene --task=<task>` lays out for seed s (`OGBenchSceneRecorder.start`: the same
target filter), played by the policy instead of the oracle; success = `info['success']` within the
step cap, which also ends the episode.
"""

from __future__ import annotations

import numpy as np

TASKS = {
    "greedy_wood": "crafter",
    "single_wood": "crafter",
    "open_drawer": "ogbench_scene",
    "close_drawer": "ogbench_scene",
    "push_button": "ogbench_scene",
}
ENVS = ("crafter", "ogbench_scene")
# Step caps: Crafter the recorder's 500 (the expert's episodes), OGBench the paper's 1,001.
DEFAULT_MAX_STEPS = {"crafter": 500, "ogbench_scene": 1001}


class TaskEnv:
    """`discrete`: an action is one index (shape (1,) int64); else float32 (action_dim,) in [-1, 1]."""

    env_name: str
    discrete: bool
    num_actions: int = 0
    action_dim: int = 1

    def __init__(self, task: str, max_steps: int):
        self.task, self.max_steps = task, max_steps
        self.steps, self.done = 0, False

    @property
    def name(self) -> str:  # what claw_pipeline.common.lookup.build_lookup reads
        return self.env_name

    def random_action(self, rng: np.random.Generator) -> np.ndarray:
        if self.discrete:
            return np.array([int(rng.integers(self.num_actions))], np.int64)
        return rng.uniform(-1.0, 1.0, self.action_dim).astype(np.float32)

    def close(self) -> None:
        pass


class CrafterTask(TaskEnv):
    env_name, discrete, num_actions = "crafter", True, 17

    def reset(self, seed: int) -> np.ndarray:
        from claw_sim.benchmarks.crafter_expert import CrafterRecorder

        self.env = CrafterRecorder.make_env(seed, self.max_steps)
        self.steps, self.done, self.wood = 0, False, 0
        return np.ascontiguousarray(self.env.reset())

    def step(self, action: np.ndarray) -> np.ndarray:
        obs, _, done, info = self.env.step(int(np.asarray(action).reshape(-1)[0]))
        self.steps += 1
        self.wood = int(info["achievements"]["collect_wood"])
        first_wood_ends = self.task == "single_wood" and self.wood > 0
        self.done = bool(done) or self.steps >= self.max_steps or first_wood_ends
        return np.ascontiguousarray(obs)

    def result(self) -> dict:
        return {"success": self.wood > 0, "wood": self.wood, "steps": self.steps,
                "died": bool(self.env._player.health <= 0)}


class OGBenchTask(TaskEnv):
    env_name, discrete, action_dim = "ogbench_scene", False, 5

    def __init__(self, task: str, max_steps: int, render: str = "default"):
        super().__init__(task, max_steps)
        from claw_sim.benchmarks.ogbench_oracle import OGBenchSceneRecorder

        self.recorder = OGBenchSceneRecorder(task=task, render=render)

    def reset(self, seed: int) -> np.ndarray:
        ob, _, self.redraws, self.layouts = self.recorder.start(seed)
        self.steps, self.done, self.success = 0, False, False
        return np.ascontiguousarray(ob)

    def step(self, action: np.ndarray) -> np.ndarray:
        action = np.clip(np.asarray(action, np.float32).reshape(-1), -1, 1)
        ob, _, _, _, info = self.recorder.env.step(action)
        self.steps += 1
        self.success = bool(info["success"])
        self.done = self.success or self.steps >= self.max_steps
        return np.ascontiguousarray(ob)

    def result(self) -> dict:
        return {"success": self.success, "steps": self.steps, "redraws": self.redraws, "layouts": self.layouts}

    def close(self) -> None:
        self.recorder.close()


def make_task_env(task: str, max_steps: int | None = None, render: str = "default") -> TaskEnv:
    if task not in TASKS:
        raise ValueError(f"--task={task!r} is not a Table 1 task; choose one of {list(TASKS)}")
    env = TASKS[task]
    steps = max_steps or DEFAULT_MAX_STEPS[env]
    return CrafterTask(task, steps) if env == "crafter" else OGBenchTask(task, steps, render)


def play_episode(env: TaskEnv, seed: int, act) -> dict:
    """One episode from `seed`; `act(frame, rng)` gives the (k, A) actions to execute next (k ≥ 1)."""
    rng = np.random.default_rng(seed)
    frame = env.reset(seed)
    while not env.done:
        for action in act(frame, rng):
            frame = env.step(action)
            if env.done:
                break
    return env.result()
