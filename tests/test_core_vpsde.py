"""VP-SDE: the schedule's closed form and the forward marginal."""

from __future__ import annotations

import torch

from lerobot_claw import VPSDE


def test_schedule_closed_form_and_monotone():
    sde = VPSDE()
    t = torch.linspace(0, 1, 101, dtype=torch.float64)
    # log mean coefficient = -1/2 ∫_0^t β(s) ds with β(s) = β0 + s (β1 - β0)
    integral = 0.1 * t + 0.5 * t**2 * (20.0 - 0.1)
    torch.testing.assert_close(sde.log_mean_coeff(t), -0.5 * integral)
    alpha = sde.alpha(t)
    assert alpha[0] == 1.0 and sde.sigma(t)[0] == 0.0
    assert (alpha[1:] < alpha[:-1]).all()
    assert alpha[-1] < 1e-4  # t=1 is essentially pure noise
    torch.testing.assert_close(sde.sigma(t) ** 2 + alpha, torch.ones_like(t))
    torch.testing.assert_close(sde.beta(torch.tensor([0.0, 1.0])), torch.tensor([0.1, 20.0]))


def test_forward_marginal_matches_empirically():
    sde = VPSDE()
    g = torch.Generator().manual_seed(0)
    n = 200_000
    for tv in (0.05, 0.3, 0.7):
        x0 = torch.full((n,), 0.8)
        t = torch.full((n,), tv)
        xt = sde.add_noise(x0, t, torch.randn(n, generator=g))
        a = sde.alpha(torch.tensor(tv))
        assert abs(xt.mean() - a.sqrt() * 0.8) < 0.01
        assert abs(xt.var() - (1 - a)) < 0.01


def test_sample_time_range_and_generator():
    sde = VPSDE(t_eps=1e-3)
    t1 = sde.sample_time(10_000, generator=torch.Generator().manual_seed(3))
    t2 = sde.sample_time(10_000, generator=torch.Generator().manual_seed(3))
    assert torch.equal(t1, t2) and t1.shape == (10_000,)
    assert t1.min() >= 1e-3 and t1.max() <= 1.0 and abs(t1.mean() - 0.5) < 0.02
