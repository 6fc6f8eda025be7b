"""The pieces of `claw-plan` (docs/reference/claw-plan.md): problems and one MPC-CEM run (or the random baseline) against a real environment.

Everything here takes plain callables and a `claw_sim.plan_envs.PlanEnv`, so the tests can plan
with an analytic world model as well as with a CLAW checkpoint.

- A **problem** is a seed: the env is reset from it, `length` uniformly random actions (drawn from a
  generator of the same seed) are played, the start frame is the observation and the last frame the
  goal. A problem that ends early (the game says done) or whose goal is already within the success
  threshold of the start is redrawn from the next derived seed (`problem_seed`), so every problem
  needs at least one action to solve.
- **Latents become actions** through `planner.nearest_neighbour_actions` against a table of
  (latent, action window) pairs: each pair (o_i, o_{i+s}) of a labelled dataset (s = the
  checkpoint's `frame_stride`) is encoded by the checkpoint's LAM and stored with the s actions
  a_i .. a_{i+s-1} that produced it, so one planned latent executes s env steps, exactly the
  transition the world model was trained to imagine (s = 1 for the benchmark recorders).
- **Success** is the pixel MSE (frames in [0, 1], 64²) of the real frame to the goal falling below
  `success_mse`, checked after every executed chunk (Algorithm 1's `while not success`).
"""

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import Tensor

from claw_pipeline.common.lookup import LookupTable
from lerobot_claw.planner import final_frame_mse, mpc_cem

REDRAWS = 20  # attempts at drawing a valid problem from one seed
SEED_STRIDE = 1_000_003  # problem_seed(base, k, attempt) = base + k + attempt * SEED_STRIDE


def problem_seed(base: int, k: int, attempt: int = 0) -> int:
    return int(base + k + attempt * SEED_STRIDE)


def frame_mse(a: np.ndarray, b: np.ndarray) -> float:
    """Pixel MSE of two uint8 HWC frames, in [0, 1] units."""
    return float(np.mean((a.astype(np.float64) / 255.0 - b.astype(np.float64) / 255.0) ** 2))


@dataclass
class Problem:
    seed: int  # the env seed the start is reset from
    attempt: int  # redraws before this one was valid
    start: np.ndarray  # (H, W, 3) uint8
    goal: np.ndarray
    actions: list  # the random actions that lead from start to goal
    start_mse: float  # MSE(start, goal)


def make_problem(env, base_seed: int, k: int, length: int, success_mse: float) -> Problem:
    """Problem k (see the module docstring); raises RuntimeError if REDRAWS draws all fail."""
    for attempt in range(REDRAWS):
        seed = problem_seed(base_seed, k, attempt)
        rng = np.random.default_rng(seed)
        start = env.reset(seed).copy()
        actions = [env.random_action(rng) for _ in range(length)]
        for a in actions:
            goal = env.step(a)
        if env.done:
            continue
        mse = frame_mse(start, goal)
        if mse > success_mse:
            return Problem(seed, attempt, start, goal.copy(), [a.tolist() for a in actions], mse)
    raise RuntimeError(
        f"{env.name}: no valid problem in {REDRAWS} draws from seed {base_seed + k} (every random rollout of "
        f"{length} steps ended early or stayed within --success_mse={success_mse} of its start)"
    )


def to_model(frame: np.ndarray, size: int) -> Tensor:
    """(H, W, 3) uint8 -> (3, size, size) float in [0, 1] (the claw processor's resize)."""
    from lerobot_policy_claw.claw.processor_claw import resize_frames

    x = torch.from_numpy(np.ascontiguousarray(frame)).permute(2, 0, 1)[None]
    return resize_frames(x, size)[0]


@dataclass
class RunResult:
    success: bool
    start_mse: float
    final_mse: float
    best_mse: float
    env_steps: int
    mpc_iterations: int
    seconds: float
    actions: list = field(default_factory=list)
    mse_per_iteration: list = field(default_factory=list)
    planned_costs: list = field(default_factory=list)  # CEM's best imagined cost per MPC iteration

    def to_json(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


class CandidateRecorder:
    """Wraps a CEM rollout_fn and keeps, per call, the `top_k` lowest-cost candidates' latents, imagined
    frames and costs (what the claw-viz `plan` view shows)."""

    def __init__(self, rollout_fn, goal: Tensor, top_k: int = 4):
        self.rollout_fn, self.goal, self.top_k = rollout_fn, goal, top_k
        self.calls: list[dict] = []

    def __call__(self, obs: Tensor, z: Tensor) -> Tensor:
        frames = self.rollout_fn(obs, z)
        costs = final_frame_mse(frames, self.goal)
        best = torch.argsort(costs)[: self.top_k]
        self.calls.append({"latents": z[best].cpu(), "frames": frames[best].cpu(), "costs": costs[best].cpu()})
        return frames


def run_plan(
    env,
    problem: Problem,
    rollout_fn: Callable[[Tensor, Tensor], Tensor],
    table: LookupTable,
    image_size: int,
    success_mse: float,
    execute: int = 5,
    max_iterations: int = 20,
    generator: torch.Generator | None = None,
    on_iteration: Callable[[dict], None] | None = None,
    **cem_kwargs,
) -> RunResult:
    """MPC-CEM from the problem's start (the env is reset from its seed) towards its goal.

    `rollout_fn((N, 3, S, S), (N, H, d)) -> (N, H, 3, S, S)`, frames in [0, 1] at the model
    resolution `image_size`. `on_iteration` gets each iteration's plan, imagined cost and real frames.
    """
    t0 = time.perf_counter()
    frame = env.reset(problem.seed)
    goal = to_model(problem.goal, image_size)
    best, mses, costs, executed, steps = frame_mse(frame, problem.goal), [], [], [], 0
    success = False
    for it in range(max_iterations):
        obs = to_model(frame, image_size)
        result = mpc_cem(rollout_fn, obs, goal, generator=generator, **cem_kwargs)
        chunk = table.actions_for(result.plan[:execute])  # (execute, s, A)
        real = []
        for window in chunk:
            for action in window:
                frame = env.step(action.astype(table.dtype))
                executed.append(np.asarray(action).tolist())
                steps += 1
                real.append(frame.copy())
                best = min(best, frame_mse(frame, problem.goal))
        mse = frame_mse(frame, problem.goal)
        mses.append(mse)
        costs.append(float(result.cost))
        if on_iteration is not None:
            on_iteration({"iteration": it, "plan": result.plan, "cost": float(result.cost), "real": real})
        if mse < success_mse:
            success = True
            break
        if env.done:
            break
    return RunResult(success, problem.start_mse, mses[-1], best, steps, len(mses), time.perf_counter() - t0,
                     executed, mses, costs)


def run_random(env, problem: Problem, chunk_steps: int, max_iterations: int, success_mse: float) -> RunResult:
    """The random-plan baseline: uniformly random actions in chunks of `chunk_steps` (as many env steps
    as one MPC iteration executes), success checked after each chunk, same budget."""
    t0 = time.perf_counter()
    rng = np.random.default_rng(problem.seed + 7_777_777)
    frame = env.reset(problem.seed)
    best, mses, executed = frame_mse(frame, problem.goal), [], []
    success = False
    for _ in range(max_iterations):
        for _ in range(chunk_steps):
            action = env.random_action(rng)
            frame = env.step(action)
            executed.append(action.tolist())
            best = min(best, frame_mse(frame, problem.goal))
        mses.append(frame_mse(frame, problem.goal))
        if mses[-1] < success_mse:
            success = True
            break
        if env.done:
            break
    return RunResult(success, problem.start_mse, mses[-1], best, len(executed), len(mses),
                     time.perf_counter() - t0, executed, mses, [])
