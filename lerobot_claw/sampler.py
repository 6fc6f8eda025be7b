"""Probability-flow ODE sampler for the VP-SDE with an ε-prediction network.

dx/dt = -½ β(t) x - ½ β(t) ∇log p_t(x) and ∇log p_t(x) ≈ -ε̂(x, t) / σ(t), so
dx/dt = -½ β(t) x + ½ β(t) ε̂(x, t) / σ(t). Euler steps go from t=1 down to t_end; the path is a
deterministic function of the initial noise.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

from .vpsde import VPSDE

EpsFn = Callable[[Tensor, Tensor], Tensor]


def probability_flow_sample(
    eps_fn: EpsFn,
    sde: VPSDE,
    noise: Tensor,
    num_steps: int = 50,
    t_end: float = 1e-3,
    final_denoise: bool = True,
) -> Tensor:
    """Integrates the PF-ODE from x(1) = noise to t_end with `num_steps` Euler steps.

    `eps_fn(x, t)` gets x of noise's shape and t of shape (B,). With `final_denoise` the last state is
    mapped to the model's x0 estimate (x - σ ε̂) / sqrt(ᾱ) at t_end, which removes the σ(t_end)≈0.01
    residual noise for one extra network call.
    """
    if num_steps < 1:
        raise ValueError(f"num_steps must be >= 1, got {num_steps}")
    b = noise.shape[0]
    ts = torch.linspace(1.0, t_end, num_steps + 1, device=noise.device, dtype=torch.float32)
    x = noise
    for i in range(num_steps):
        t = ts[i].expand(b)
        eps = eps_fn(x, t).to(x.dtype)
        beta = sde._expand(sde.beta(t), x)
        drift = -0.5 * beta * x + 0.5 * beta * eps / sde._expand(sde.sigma(t), x)
        x = x + drift * (ts[i + 1] - ts[i]).to(x.dtype)
    if final_denoise:
        t = ts[-1].expand(b)
        eps = eps_fn(x, t).to(x.dtype)
        x = (x - sde._expand(sde.sigma(t), x) * eps) / sde._expand(torch.exp(sde.log_mean_coeff(t)), x)
    return x


def sample_from_generator(
    eps_fn: EpsFn,
    sde: VPSDE,
    shape: tuple[int, ...],
    generator: torch.Generator | None = None,
    num_steps: int = 50,
    t_end: float = 1e-3,
    final_denoise: bool = True,
    device: torch.device | str | None = None,
) -> Tensor:
    """Draws the initial noise from `generator` (on its device) and runs `probability_flow_sample`."""
    device = (
        torch.device(device) if device is not None else (generator.device if generator is not None else None)
    )
    noise = torch.randn(
        shape, generator=generator, device=generator.device if generator is not None else device
    )
    return probability_flow_sample(eps_fn, sde, noise.to(device), num_steps, t_end, final_denoise)
