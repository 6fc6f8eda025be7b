"""Visual planning with MPC-CEM over latent actions (supplement §A.5, Algorithm 1).

Choices the paper leaves open:
- Diagonal Gaussian: with 32 elites a full covariance over horizon x 32 = 160 dims is singular, so
  each latent coordinate gets its own std (floored at `min_std` so the search never freezes).
- `project_to_sphere`: LAM latents are unit-norm and the world model never saw anything else, so
  samples are normalised per step before the rollout; the elites' statistics are taken on the
  projected samples. A model with another latent space passes `project_to_sphere=False` and its own
  `project` (e.g. LAPO's quantiser) and `init_mean` / `init_std` (e.g. its prior or codebook spread);
  the same rule holds: the rollout and the elites' statistics see the projected samples.
- The best sequence is the best seen over all CEM iterations (Algorithm 1 ranks the last batch;
  keeping the overall best can only lower the returned cost).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor

RolloutFn = Callable[[Tensor, Tensor], Tensor]  # (N, C, H, W), (N, horizon, d) -> (N, horizon, C, H, W)


def final_frame_mse(pred_frames: Tensor, goal: Tensor) -> Tensor:
    """Pixel MSE between each rollout's last frame (N, horizon, C, H, W) and the goal (C, H, W) -> (N,)."""
    return (pred_frames[:, -1].float() - goal.float()).pow(2).flatten(1).mean(dim=1)


@dataclass
class CEMResult:
    plan: Tensor  # (horizon, d) best latent sequence found
    cost: float  # its cost
    mean: Tensor  # (horizon, d) final sampling mean
    std: Tensor  # (horizon, d) final sampling std


def mpc_cem(
    rollout_fn: RolloutFn,
    obs: Tensor,
    goal: Tensor,
    horizon: int = 5,
    num_samples: int = 64,
    num_elites: int = 32,
    iterations: int = 5,
    latent_dim: int = 32,
    init_std: float | Tensor = 1.0,
    min_std: float = 0.05,
    project_to_sphere: bool = True,
    project: Callable[[Tensor], Tensor] | None = None,
    cost_fn: Callable[[Tensor, Tensor], Tensor] = final_frame_mse,
    generator: torch.Generator | None = None,
    init_mean: Tensor | None = None,
) -> CEMResult:
    """One CEM optimisation of a latent plan from `obs` (C, H, W) towards `goal` (C, H, W).

    `init_mean` (horizon, d) and `init_std` (a float, or a tensor broadcastable to (horizon, d)) set
    the first sampling distribution; `project` maps (N, horizon, d) samples into the model's latent
    space (after the sphere projection, if that is on)."""
    if not 0 < num_elites <= num_samples:
        raise ValueError(f"num_elites must be in 1..num_samples={num_samples}, got {num_elites}")
    obs = obs.squeeze(0) if obs.dim() == 4 else obs
    goal = goal.squeeze(0) if goal.dim() == 4 else goal
    device = obs.device
    mean = (
        torch.zeros(horizon, latent_dim, device=device) if init_mean is None else init_mean.to(device).float()
    )
    std = torch.as_tensor(init_std, dtype=torch.float32, device=device).expand(horizon, latent_dim).clone()
    obs_batch = obs.unsqueeze(0).expand(num_samples, *obs.shape)
    best_plan, best_cost = mean.clone(), float("inf")
    for _ in range(iterations):
        gen_device = generator.device if generator is not None else device
        eps = torch.randn((num_samples, horizon, latent_dim), generator=generator, device=gen_device).to(
            device
        )
        samples = mean + std * eps
        if project_to_sphere:
            samples = F.normalize(samples, dim=-1)
        if project is not None:
            samples = project(samples)
        with torch.no_grad():
            costs = cost_fn(rollout_fn(obs_batch, samples), goal).float()  # (N,)
        order = torch.argsort(costs)
        elites = samples[order[:num_elites]]
        if costs[order[0]] < best_cost:
            best_cost, best_plan = float(costs[order[0]]), samples[order[0]].clone()
        mean = elites.mean(dim=0)
        std = elites.std(dim=0, unbiased=False).clamp_min(min_std)
    return CEMResult(plan=best_plan, cost=best_cost, mean=mean, std=std)


def run_mpc(
    rollout_fn: RolloutFn,
    env_step: Callable[[Tensor, Tensor], Tensor],
    obs: Tensor,
    goal: Tensor,
    execute: int = 5,
    max_iterations: int = 20,
    success_threshold: float | None = None,
    distance_fn: Callable[[Tensor, Tensor], float] | None = None,
    **cem_kwargs,
) -> tuple[list[Tensor], Tensor]:
    """Algorithm 1's outer loop: plan with CEM, execute the first `execute` latents, replan.

    `env_step(obs, latents (k, d)) -> new obs` runs the real system. Stops after `max_iterations`
    replans or once `distance_fn(obs, goal) < success_threshold`. Returns (executed latents, last obs).
    """
    distance_fn = distance_fn or (lambda a, b: float((a.float() - b.float()).pow(2).mean()))
    executed: list[Tensor] = []
    for _ in range(max_iterations):
        result = mpc_cem(rollout_fn, obs, goal, **cem_kwargs)
        step = result.plan[:execute]
        obs = env_step(obs, step)
        executed.extend(step.unbind(0))
        if success_threshold is not None and distance_fn(obs, goal) < success_threshold:
            break
    return executed, obs


def nearest_neighbour_actions(
    latents: Tensor, reference_latents: Tensor, reference_actions: Tensor
) -> Tensor:
    """Maps latents (..., d) to real actions by cosine nearest neighbour in a labelled reference set.

    reference_latents (M, d), reference_actions (M, a) -> (..., a). The paper retrieves the closest
    labelled latent to turn planned latents into robot actions.
    """
    if reference_latents.shape[0] != reference_actions.shape[0]:
        raise ValueError(
            f"{reference_latents.shape[0]} reference latents but {reference_actions.shape[0]} reference actions"
        )
    query = F.normalize(latents.float().reshape(-1, latents.shape[-1]), dim=-1)
    ref = F.normalize(reference_latents.float(), dim=-1)
    idx = (query @ ref.T).argmax(dim=-1)
    return reference_actions[idx].reshape(*latents.shape[:-1], reference_actions.shape[-1])
