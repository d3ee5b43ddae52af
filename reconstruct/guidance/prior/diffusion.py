"""DDPM noise schedule, the training loss and a DDIM sampler for the embedded prior.

Images are ``(B, C, H, W)`` in [-1, 1] (normal maps, and nearness maps, mapped ``2 * rgb - 1``).
The forward process is ``x_t = sqrt(a_t) x_0 + sqrt(1 - a_t) eps`` with ``a_t =
alphas_cumprod[t]``, t in ``[0, T)``; the model predicts ``eps``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
from torch import Tensor

from reconstruct.guidance.sds import guided_eps_fn

EpsFn = Callable[[Tensor, Tensor, Tensor], Tensor]


def linear_alphas_cumprod(steps: int = 1000, beta_start: float = 1e-4,
                          beta_end: float = 0.02) -> Tensor:
    """(steps,) float32 ``alphas_cumprod`` of the DDPM linear beta schedule."""
    betas = torch.linspace(beta_start, beta_end, steps, dtype=torch.float64)
    return torch.cumprod(1.0 - betas, dim=0).float()


def add_noise(x0: Tensor, t: Tensor, noise: Tensor, alphas_cumprod: Tensor) -> Tensor:
    """``x_t`` for images x0 (B, C, H, W), timesteps t (B,) and noise like x0."""
    a = alphas_cumprod[t].reshape(-1, 1, 1, 1)
    return a.sqrt() * x0 + (1.0 - a).sqrt() * noise


def denoising_loss(eps_model: EpsFn, x0: Tensor, cond: Tensor, alphas_cumprod: Tensor,
                   generator: torch.Generator | None = None,
                   t: Tensor | None = None) -> Tensor:
    """Mean squared error of the predicted noise (the DDPM "simple" loss), t uniform unless given.

    x0 (B, C, H, W) in [-1, 1]; cond (B, D) prompt vectors. Differentiable w.r.t. the model.
    """
    b = x0.shape[0]
    if t is None:
        t = torch.randint(0, alphas_cumprod.shape[0], (b,), generator=generator)
    noise = torch.randn(x0.shape, generator=generator)
    pred = eps_model(add_noise(x0, t, noise, alphas_cumprod), t, cond)
    return (pred - noise).pow(2).mean()


@torch.no_grad()
def noise_errors(eps_model: EpsFn, x0: Tensor, cond: Tensor, alphas_cumprod: Tensor,
                 timesteps: Sequence[int], generator: torch.Generator) -> list[float]:
    """:func:`denoising_loss` of the whole batch at each of ``timesteps`` in turn, the noise of
    each drawn from ``generator`` (the same seed gives the same numbers)."""
    return [float(denoising_loss(eps_model, x0, cond, alphas_cumprod, generator,
                                 torch.full((x0.shape[0],), int(t), dtype=torch.long)))
            for t in timesteps]


def ddim_step(x: Tensor, eps: Tensor, a: Tensor, a_next: Tensor) -> Tensor:
    """One deterministic DDIM step (eta 0) of ``x`` with noise estimate ``eps`` from
    ``alpha_bar`` ``a`` to ``a_next`` (broadcastable), the clean estimate clamped to [-1, 1]."""
    x0 = ((x - (1 - a).sqrt() * eps) / a.sqrt()).clamp(-1.0, 1.0)
    return a_next.sqrt() * x0 + (1 - a_next).sqrt() * eps


@torch.no_grad()
def sdedit(x0: Tensor, t: Tensor, noise: Tensor, eps_fn: Callable[[Tensor, Tensor], Tensor],
           alphas_cumprod: Tensor, steps: int) -> Tensor:
    """SDEdit: images ``x0`` (B, C, H, W) in [-1, 1] noised to timesteps ``t`` (B,) with
    ``noise``, then ``steps`` DDIM steps to ``t = 0`` through ``round(t (1 - j / steps))``,
    ``j = 0..steps-1``; ``eps_fn(x, t)`` is the (guided) noise estimate. Returns (B, C, H, W)."""
    abar = alphas_cumprod.to(torch.float32)

    def col(v: Tensor) -> Tensor:
        return v.reshape(-1, 1, 1, 1)

    def at(j: int) -> Tensor:
        return (t.double() * (1 - j / steps)).round().long()

    x = add_noise(x0.float(), t, noise, abar)
    for j in range(steps):
        a_next = col(abar[at(j + 1)]) if j + 1 < steps else torch.ones(())
        x = ddim_step(x, eps_fn(x, at(j)), col(abar[at(j)]), a_next)
    return x.clamp(-1.0, 1.0)


@torch.no_grad()
def ddim_sample(eps_model: EpsFn, cond: Tensor, uncond: Tensor, alphas_cumprod: Tensor,
                shape: tuple[int, int, int, int], steps: int = 50, guidance_scale: float = 3.0,
                generator: torch.Generator | None = None) -> Tensor:
    """Deterministic DDIM (eta 0) samples (B, C, H, W) in [-1, 1] with classifier-free guidance.

    cond / uncond: (1 or B, D) prompt and null vectors; guidance_scale s: standard CFG
    ``eps_u + s (eps_c - eps_u)`` (s = 1: conditional only).
    """
    b = shape[0]
    eps_fn = guided_eps_fn(eps_model, cond, uncond, b, guidance_scale, "standard")
    num_t = alphas_cumprod.shape[0]
    ts = torch.linspace(num_t - 1, 0, steps).round().long()
    x = torch.randn(shape, generator=generator)
    for i, t in enumerate(ts):
        eps = eps_fn(x, t.repeat(b))
        a_prev = alphas_cumprod[ts[i + 1]] if i + 1 < len(ts) else torch.tensor(1.0)
        x = ddim_step(x, eps, alphas_cumprod[t], a_prev)
    return x.clamp(-1.0, 1.0)
