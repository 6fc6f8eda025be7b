"""Probability-flow ODE sampler for the VP-SDE with an ε-prediction network.

dx/dt = -½ β(t) x - ½ β(t) ∇log p_t(x) and ∇log p_t(x) ≈ -ε̂(x, t) / σ(t), so
dx/dt = -½ β(t) x + ½ β(t) ε̂(x, t) / σ(t). Euler steps go from t=1 down to t_end; the path is a
deterministic function of the initial noise.

`sample(..., sampler=...)` adds faster solvers of the same ODE (`SAMPLERS`: euler, ddim, heun,
dpmpp_2m); euler is `probability_flow_sample` itself and stays the default everywhere.
"""

from __future__ import annotations

import math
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


# Fast solvers for the same ODE. Both work in log-SNR time λ(t) = log(sqrt(ᾱ)/σ), where the PF-ODE
# is semi-linear: with x̃ = x / sqrt(ᾱ) and σ̃ = σ / sqrt(ᾱ) = e^{-λ} it reads dx̃/dσ̃ = ε̂(x, t)
# (Song et al. 2021, DDIM's ODE; Karras et al. 2022), and its exact solution is
# x_s = (σ_s/σ_t) x_t + σ_s ∫ e^{λ} x̂0 dλ (Lu et al. 2022, DPM-Solver++). Their steps are
# uniform in λ between t=1 and t_end.
SAMPLERS = ("euler", "ddim", "heun", "dpmpp_2m")


def check_sampler(name: str) -> str:
    if name not in SAMPLERS:
        raise ValueError(f"sampler must be one of {', '.join(SAMPLERS)}, got {name!r}")
    return name


def network_calls(sampler: str, num_steps: int, final_denoise: bool = True) -> int:
    """Network evaluations of one `sample` call: 2 per Heun step, 1 per step otherwise, +1 to denoise."""
    per_step = 2 if check_sampler(sampler) == "heun" else 1
    return per_step * num_steps + int(final_denoise)


def log_snr(sde: VPSDE, t: Tensor) -> Tensor:
    """λ(t) = log sqrt(ᾱ) - log σ."""
    return sde.log_mean_coeff(t) - torch.log(sde.sigma(t))


def time_from_log_snr(sde: VPSDE, lam: Tensor) -> Tensor:
    """Inverse of `log_snr` for the linear β schedule.

    The positive root t of log sqrt(ᾱ(t)) = -½ softplus(-2λ), a quadratic in t.
    """
    log_mean = -0.5 * torch.nn.functional.softplus(-2.0 * lam)
    d = sde.beta_1 - sde.beta_0
    if d == 0.0:
        return -2.0 * log_mean / sde.beta_0
    return (-sde.beta_0 + torch.sqrt(sde.beta_0**2 - 4.0 * d * log_mean)) / d


def _log_snr_grid(sde: VPSDE, num_steps: int, t_end: float, device) -> Tensor:
    ends = torch.tensor([1.0, t_end], dtype=torch.float64)
    lam = log_snr(sde, ends)
    grid = torch.linspace(float(lam[0]), float(lam[1]), num_steps + 1, dtype=torch.float64)
    ts = time_from_log_snr(sde, grid)
    ts[0], ts[-1] = 1.0, t_end  # exact end points (the inverse is exact up to rounding)
    return ts.to(device=device, dtype=torch.float32)


def sample(
    eps_fn: EpsFn,
    sde: VPSDE,
    noise: Tensor,
    sampler: str = "euler",
    num_steps: int = 50,
    t_end: float = 1e-3,
    final_denoise: bool = True,
) -> Tensor:
    """Integrates the PF-ODE from x(1) = noise to t_end with the named solver; deterministic given `noise`.

    - `euler`: `probability_flow_sample` (the paper's sampler; steps uniform in t).
    - `ddim`: first-order exponential integrator (DDIM, = DPM-Solver++ 1): exact when x̂0 is constant.
    - `heun`: Heun's 2nd-order method on dx̃/dσ̃ = ε̂ (Karras et al. 2022); 2 network calls per step.
    - `dpmpp_2m`: DPM-Solver++(2M) (Lu et al. 2022), multistep, data prediction x̂0 = (x - σ ε̂)/sqrt(ᾱ);
      1 network call per step, the first step is first order.
    `network_calls` gives the exact count, the final denoise (as in `probability_flow_sample`) included.
    """
    check_sampler(sampler)
    if num_steps < 1:
        raise ValueError(f"num_steps must be >= 1, got {num_steps}")
    if sampler == "euler":
        return probability_flow_sample(eps_fn, sde, noise, num_steps, t_end, final_denoise)
    b = noise.shape[0]
    ts = _log_snr_grid(sde, num_steps, t_end, noise.device)
    mean = torch.exp(sde.log_mean_coeff(ts.double()))  # sqrt(ᾱ) per grid point
    std = sde.sigma(ts.double())
    lam = torch.log(mean) - torch.log(std)

    def x0_of(x: Tensor, i: int, eps: Tensor) -> Tensor:
        return (x - float(std[i]) * eps) / float(mean[i])

    x, prev_x0 = noise, None
    for i in range(num_steps):
        eps = eps_fn(x, ts[i].expand(b)).to(x.dtype)
        if sampler == "heun":
            s_i, s_j = float(std[i] / mean[i]), float(std[i + 1] / mean[i + 1])  # σ̃ = e^{-λ}
            x_tilde = x / float(mean[i])
            pred = x_tilde + (s_j - s_i) * eps
            eps_j = eps_fn(pred * float(mean[i + 1]), ts[i + 1].expand(b)).to(x.dtype)
            x = (x_tilde + (s_j - s_i) * 0.5 * (eps + eps_j)) * float(mean[i + 1])
            continue
        x0 = x0_of(x, i, eps)
        h = float(lam[i + 1] - lam[i])
        d = x0
        if sampler == "dpmpp_2m" and prev_x0 is not None:
            r = float(lam[i] - lam[i - 1]) / h
            d = (1.0 + 0.5 / r) * x0 - (0.5 / r) * prev_x0
        x = float(std[i + 1] / std[i]) * x - float(mean[i + 1]) * math.expm1(-h) * d
        prev_x0 = x0
    if final_denoise:
        eps = eps_fn(x, ts[-1].expand(b)).to(x.dtype)
        x = x0_of(x, num_steps, eps)
    return x
