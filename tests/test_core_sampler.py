"""Probability-flow ODE sampler: determinism and a full loop with an exact ε model."""

from __future__ import annotations

import torch

from lerobot_claw import VPSDE, probability_flow_sample, sample_from_generator


def point_mass_eps(sde: VPSDE, target: torch.Tensor):
    """The exact ε-prediction when the data distribution is a point mass at `target`."""

    def eps_fn(x, t):
        mean = torch.exp(sde.log_mean_coeff(t)).view(-1, *[1] * (x.dim() - 1))
        std = sde.sigma(t).view(-1, *[1] * (x.dim() - 1))
        return (x - mean * target) / std

    return eps_fn


def test_deterministic_given_noise():
    sde = VPSDE()
    weight = torch.randn(3, 3)

    def eps_fn(x, t):  # a fixed nonlinear "network"
        return torch.tanh(x @ weight) * t.view(-1, 1, 1)

    n1 = torch.randn(2, 4, 3, generator=torch.Generator().manual_seed(0))
    n2 = torch.randn(2, 4, 3, generator=torch.Generator().manual_seed(1))
    a = probability_flow_sample(eps_fn, sde, n1.clone(), num_steps=10)
    b = probability_flow_sample(eps_fn, sde, n1.clone(), num_steps=10)
    assert torch.equal(a, b)
    assert not torch.allclose(a, probability_flow_sample(eps_fn, sde, n2, num_steps=10))
    g1 = sample_from_generator(eps_fn, sde, (2, 4, 3), torch.Generator().manual_seed(0), num_steps=10)
    assert torch.equal(g1, a)


def test_full_loop_lands_on_the_point_mass_and_improves_with_steps():
    sde = VPSDE()
    target = torch.linspace(-0.9, 0.9, 48).view(1, 3, 4, 4)
    eps_fn = point_mass_eps(sde, target)
    noise = torch.randn(8, 3, 4, 4, generator=torch.Generator().manual_seed(0))
    # For a point mass ε along the exact ODE path is constant: x(t) = sqrt(ᾱ(t)) x* + σ(t) ε(1).
    t1, t_end = torch.tensor(1.0), torch.tensor(1e-3)
    eps1 = (noise - sde.alpha(t1).sqrt() * target) / sde.sigma(t1)
    exact = sde.alpha(t_end).sqrt() * target + sde.sigma(t_end) * eps1
    errors = []
    for steps in (5, 20, 100):
        x = probability_flow_sample(eps_fn, sde, noise, num_steps=steps, final_denoise=False)
        errors.append(float((x - exact).abs().max()))
    assert errors[0] > errors[1] > errors[2], errors
    assert errors[2] < 0.03, errors
    assert float((x - target).abs().max()) < 0.1  # σ(t_end) ≈ 0.01 of residual noise is left
    x = probability_flow_sample(eps_fn, sde, noise, num_steps=50)  # with the final x0 step
    torch.testing.assert_close(x, target.expand_as(x), atol=1e-3, rtol=0)
