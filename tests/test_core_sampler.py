"""Probability-flow ODE samplers: determinism, a full loop with an exact ε model, the convergence order
of the fast solvers on Gaussian data (exact PF-ODE solution in closed form). Pure torch; the
`--policy.sampler` flag is tested in tests/test_claw_policy.py."""

from __future__ import annotations

import math

import pytest
import torch

from lerobot_claw import (
    SAMPLERS,
    VPSDE,
    network_calls,
    probability_flow_sample,
    sample,
    sample_from_generator,
)
from lerobot_claw.sampler import log_snr, time_from_log_snr

FAST = ("ddim", "heun", "dpmpp_2m")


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


def test_every_sampler_is_deterministic_given_noise_and_counts_its_calls():
    sde = VPSDE()
    weight = torch.randn(3, 3, generator=torch.Generator().manual_seed(2))
    calls = []

    def eps_fn(x, t):
        calls.append(1)
        return torch.tanh(x @ weight) * t.view(-1, 1, 1)

    n1 = torch.randn(2, 4, 3, generator=torch.Generator().manual_seed(0))
    n2 = torch.randn(2, 4, 3, generator=torch.Generator().manual_seed(1))
    for name in SAMPLERS:
        calls.clear()
        a = sample(eps_fn, sde, n1.clone(), name, num_steps=4)
        assert len(calls) == network_calls(name, 4), name
        assert torch.equal(a, sample(eps_fn, sde, n1.clone(), name, num_steps=4)), name
        assert not torch.allclose(a, sample(eps_fn, sde, n2, name, num_steps=4)), name
    assert torch.equal(sample(eps_fn, sde, n1, "euler", 7), probability_flow_sample(eps_fn, sde, n1, 7))
    assert network_calls("heun", 4) == 9 and network_calls("dpmpp_2m", 9) == 10
    assert network_calls("euler", 50, final_denoise=False) == 50


def test_bad_sampler_name_or_steps_fail():
    eps_fn = lambda x, t: x  # noqa: E731
    with pytest.raises(ValueError, match="sampler must be one of euler, ddim, heun, dpmpp_2m"):
        sample(eps_fn, VPSDE(), torch.zeros(1, 2), "rk45")
    with pytest.raises(ValueError, match="num_steps"):
        sample(eps_fn, VPSDE(), torch.zeros(1, 2), "heun", num_steps=0)


def test_log_snr_inverse():
    for sde in (VPSDE(), VPSDE(beta_0=1.0, beta_1=1.0)):
        t = torch.tensor([1e-3, 0.1, 0.5, 1.0], dtype=torch.float64)
        torch.testing.assert_close(time_from_log_snr(sde, log_snr(sde, t)), t)


def test_fast_samplers_land_on_the_point_mass():
    sde = VPSDE()
    target = torch.linspace(-0.9, 0.9, 48).view(1, 3, 4, 4)
    noise = torch.randn(8, 3, 4, 4, generator=torch.Generator().manual_seed(0))
    for name in FAST:  # x̂0 is constant along the path, so the exponential integrators are exact
        x = sample(point_mass_eps(sde, target), sde, noise, name, num_steps=3)
        torch.testing.assert_close(x, target.expand_as(x), atol=1e-4, rtol=0)


def test_convergence_order_on_gaussian_data():
    """Data N(μ, s²) per dim: ε̂ = σ (x - sqrt(ᾱ) μ) / (ᾱ s² + σ²) is exact, and the PF-ODE keeps the
    standardised value (x - sqrt(ᾱ) μ) / sqrt(ᾱ s² + σ²) constant. Error at t_end vs the step count."""
    sde, s = VPSDE(), 0.3
    mu = torch.linspace(-0.5, 0.5, 16, dtype=torch.float64)

    def eps_fn(x, t):
        mean, std = torch.exp(sde.log_mean_coeff(t)).view(-1, 1), sde.sigma(t).view(-1, 1)
        return std * (x - mean * mu) / (mean**2 * s**2 + std**2)

    def spread(t):
        t = torch.tensor(t, dtype=torch.float64)
        mean = torch.exp(sde.log_mean_coeff(t))
        return mean, torch.sqrt(mean**2 * s**2 + sde.sigma(t) ** 2)

    noise = torch.randn(32, 16, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    (m1, v1), (me, ve) = spread(1.0), spread(1e-3)
    exact = me * mu + ve * (noise - m1 * mu) / v1
    order, error40 = {}, {}
    for name in SAMPLERS:
        errs = [
            float((sample(eps_fn, sde, noise, name, n, final_denoise=False) - exact).abs().max())
            for n in (40, 80)
        ]
        order[name], error40[name] = math.log2(errs[0] / errs[1]), errs[0]
    assert 0.8 < order["euler"] < 1.2 and 0.8 < order["ddim"] < 1.2, order
    assert order["heun"] > 1.8 and order["dpmpp_2m"] > 1.8, order
    assert error40["dpmpp_2m"] < error40["euler"] / 5 and error40["heun"] < error40["euler"] / 3, error40

