"""MPC-CEM finds a known target with an analytic rollout; nearest-neighbour action retrieval."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from lerobot_claw import mpc_cem, nearest_neighbour_actions, run_mpc


def point_rollout(obs: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
    """A 'world' whose image is a point that moves by 0.5·z per step: frames (N, H, d, 1, 1)."""
    positions = obs.flatten(1)[:, None] + 0.5 * torch.cumsum(z, dim=1)
    return positions[..., None, None]


def test_cem_reaches_a_reachable_goal():
    d, horizon = 4, 5
    g = torch.Generator().manual_seed(0)
    true_plan = F.normalize(torch.randn(horizon, d, generator=g), dim=-1)
    obs = torch.zeros(d, 1, 1)
    goal = point_rollout(obs[None], true_plan[None])[0, -1]
    random_cost = float(
        (
            point_rollout(
                obs[None].expand(64, -1, -1, -1),
                F.normalize(torch.randn(64, horizon, d, generator=g), dim=-1),
            )[:, -1]
            - goal
        )
        .pow(2)
        .flatten(1)
        .mean(1)
        .mean()
    )
    result = mpc_cem(point_rollout, obs, goal, horizon=horizon, latent_dim=d, iterations=8, generator=g)
    assert result.plan.shape == (horizon, d)
    torch.testing.assert_close(result.plan.norm(dim=-1), torch.ones(horizon))
    assert result.cost < 0.05 * random_cost, (result.cost, random_cost)
    final = point_rollout(obs[None], result.plan[None])[0, -1]
    assert abs(float((final - goal).pow(2).mean()) - result.cost) < 1e-6  # the reported cost is the plan's


def test_mpc_loop_executes_and_stops_on_success():
    # The goal is ~5 unit steps away; a plan of 3 steps ends on it once it is within reach, and its
    # first 2 steps then end within one step (0.5, an MSE of at most 0.25 / 3) of it.
    d, execute, horizon, budget, threshold = 3, 2, 3, 6, 0.1
    obs = torch.zeros(d, 1, 1)
    goal = torch.tensor([2.0, -1.0, 1.0]).view(d, 1, 1)
    sent = []  # what the loop gave the "real system", call by call

    def env_step(o, latents):
        sent.append(latents.clone())
        return point_rollout(o[None], latents[None])[0, -1]

    executed, final = run_mpc(
        point_rollout, env_step, obs, goal, execute=execute, max_iterations=budget, success_threshold=threshold,
        horizon=horizon, latent_dim=d, iterations=6, generator=torch.Generator().manual_seed(1),
    )  # fmt: skip
    # Each replan executes the first `execute` of its `horizon` planned latents (not the whole
    # plan), and the returned list is exactly what was executed, in order.
    assert [len(step) for step in sent] == [execute] * len(sent)
    assert len(executed) == execute * len(sent) and torch.equal(torch.stack(executed), torch.cat(sent))
    torch.testing.assert_close(final.flatten(), 0.5 * torch.stack(executed).sum(0))
    # It stops at the first replan after which the goal is within the threshold, before the budget.
    reached = 0.5 * torch.cumsum(torch.cat(sent), dim=0)[execute - 1 :: execute]  # position after each call
    errors = (reached - goal.flatten()).pow(2).mean(dim=1)
    assert 1 < len(sent) < budget and bool((errors[:-1] >= threshold).all()) and errors[-1] < threshold, errors


def test_nearest_neighbour_actions():
    ref_z = F.normalize(torch.tensor([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]]), dim=-1)
    ref_a = torch.tensor([[10.0], [20.0], [30.0]])
    query = torch.tensor([[[0.9, 0.1], [-0.8, 0.3]], [[0.1, 0.7], [1.0, -0.2]]])
    out = nearest_neighbour_actions(query, ref_z, ref_a)
    assert out.shape == (2, 2, 1)
    assert out.flatten().tolist() == [10.0, 30.0, 20.0, 10.0]
