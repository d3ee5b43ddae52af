"""Score distillation sampling: pure functions and the one generic SDS step every backend uses.

Conventions (threestudio's, which the TouchAnything code uses):

* timesteps are integers in ``[0, num_train_timesteps)``; the bounds are fractions of
  ``num_train_timesteps`` linearly annealed from a start to an end value
  (:func:`timestep_bounds`), and ``t`` is drawn uniformly from the inclusive range;
* the noisy sample is ``x_t = sqrt(alpha_bar_t) x_0 + sqrt(1 - alpha_bar_t) eps`` (what
  ``DDPMScheduler.add_noise`` computes);
* the loss is ``0.5 * ||z - sg(z - g)||^2 / B`` with ``g = w(t) (eps_hat - eps)``, so its gradient
  w.r.t. the latents ``z`` is ``g / B``; with ``cfg_form = "csd"`` (classifier score
  distillation, Yu et al. 2023) ``g = w(t) s (eps_text - eps_uncond)``: the guidance term alone,
  without the unconditional model's denoising residual ``eps_uncond - eps``, whose injected
  noise makes most of a single draw's variance.

Random draws inside :func:`score_distillation` happen in this order from one generator: the
timesteps ``t`` (B,), then the noise ``eps`` (shape of the latents, float32).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
from torch import Tensor

from reconstruct.guidance.base import GuidanceOutput
from reconstruct.guidance.config import CFG_FORMS, WEIGHTINGS, SDSConfig

EpsFn = Callable[[Tensor, Tensor, Tensor], Tensor]


def anneal_fraction(step: int, config: SDSConfig) -> float:
    """Progress of the linear annealing in [0, 1]: 0 up to ``anneal_start``, 1 after
    ``anneal_start + anneal_steps`` (1 from ``anneal_start`` when ``anneal_steps == 0``)."""
    if step < config.anneal_start:
        return 0.0
    if config.anneal_steps == 0:
        return 1.0
    return min(max((step - config.anneal_start) / config.anneal_steps, 0.0), 1.0)


def fraction_timestep(frac: float, num_train_timesteps: int = 1000) -> int:
    """``int(num_train_timesteps * frac)`` as threestudio takes it, with a 1e-9 guard (0.035 of
    1000 gives 35, not 34), clipped to ``num_train_timesteps - 1``."""
    return min(int(math.floor(num_train_timesteps * frac + 1e-9)), num_train_timesteps - 1)


def timestep_bounds(
    step: int, config: SDSConfig, num_train_timesteps: int = 1000
) -> tuple[int, int]:
    """Inclusive integer timestep range ``(t_min, t_max)`` at optimisation ``step``.

    Each bound fraction goes linearly from ``config.min_step[0]`` / ``max_step[0]`` to
    ``[1]`` over ``anneal_steps`` (threestudio's ``[0.05, 0.02]``-over-N-steps schedule is this
    linear interpolation), then :func:`fraction_timestep`.
    """
    a = anneal_fraction(step, config)

    def bound(pair: tuple[float, float]) -> int:
        return fraction_timestep(pair[0] + (pair[1] - pair[0]) * a, num_train_timesteps)

    t_min, t_max = bound(config.min_step), bound(config.max_step)
    return min(t_min, t_max), t_max


def sample_timesteps(
    batch: int,
    t_min: int,
    t_max: int,
    generator: torch.Generator | None = None,
    device: torch.device | str | None = None,
) -> Tensor:
    """(batch,) long timesteps uniform in the inclusive range ``[t_min, t_max]``.

    Drawn on the generator's device (so a CPU generator works for CUDA latents), then moved.
    """
    gen_device = generator.device if generator is not None else device
    t = torch.randint(t_min, t_max + 1, (batch,), generator=generator, device=gen_device)
    return t.to(device) if device is not None else t


def sds_weights(alpha_bar: Tensor, mode: str) -> Tensor:
    """``w(t)`` from ``alpha_bar = alphas_cumprod[t]`` (B,): ``sds`` ``1 - alpha_bar``,
    ``fantasia3d`` ``sqrt(alpha_bar) * (1 - alpha_bar)``, ``uniform`` ones."""
    if mode == "sds":
        return 1.0 - alpha_bar
    if mode == "fantasia3d":
        return alpha_bar.sqrt() * (1.0 - alpha_bar)
    if mode == "uniform":
        return torch.ones_like(alpha_bar)
    raise ValueError(f"unknown SDS weighting {mode!r}; use one of: {', '.join(WEIGHTINGS)}")


def cfg(eps_uncond: Tensor, eps_text: Tensor, scale: float, form: str = "threestudio") -> Tensor:
    """Classifier-free guidance.

    ``threestudio``: ``eps_text + scale * (eps_text - eps_uncond)`` (standard CFG with
    ``scale + 1``; the paper's 35 is meant in this form). ``standard``:
    ``eps_uncond + scale * (eps_text - eps_uncond)``.
    """
    if form == "threestudio":
        return eps_text + scale * (eps_text - eps_uncond)
    if form == "standard":
        return eps_uncond + scale * (eps_text - eps_uncond)
    raise ValueError(f"unknown cfg_form {form!r}; use one of: {', '.join(CFG_FORMS)}")


def sds_grad(eps_hat: Tensor, eps: Tensor, w: Tensor) -> Tensor:
    """``g = w (eps_hat - eps)`` in float32, NaN/inf replaced by 0; ``w`` (B,) broadcast."""
    w4 = w.float().reshape(-1, *([1] * (eps.dim() - 1)))
    return torch.nan_to_num(w4 * (eps_hat.float() - eps.float()), nan=0.0, posinf=0.0, neginf=0.0)


def sds_loss(latents: Tensor, eps_hat: Tensor, eps: Tensor, w: Tensor) -> Tensor:
    """``0.5 * ||z - sg(z - g)||^2 / B`` with ``g = w (eps_hat - eps)`` (float32 scalar).

    Its gradient w.r.t. ``latents`` is exactly ``g / B``. Written as
    ``0.5 ||g||^2 / B + sum((z - sg(z)) * g) / B``, equal in value and gradient to the form above,
    so the gradient does not go through the cancellation ``z - (z - g)`` (which loses bits in
    fp16); ``eps_hat``, ``eps`` and ``w`` are treated as constants.
    """
    return _loss_from_grad(latents, sds_grad(eps_hat.detach(), eps.detach(), w.detach()))


def _loss_from_grad(latents: Tensor, g: Tensor) -> Tensor:
    """``0.5 ||g||^2 / B + sum((z - sg(z)) * g) / B``: value of the SDS loss, gradient ``g / B``."""
    batch = latents.shape[0]
    z = latents.float()
    return 0.5 * g.pow(2).sum() / batch + ((z - z.detach()) * g).sum() / batch


def _expand(cond: Tensor, batch: int) -> Tensor:
    """Conditioning with leading dimension 1 or ``batch`` -> leading dimension ``batch``."""
    if cond.shape[0] == batch:
        return cond
    if cond.shape[0] == 1:
        return cond.expand(batch, *cond.shape[1:])
    raise ValueError(f"conditioning has batch {cond.shape[0]}; expected 1 or {batch}")


def guided_eps_fn(eps_model: EpsFn, cond: Tensor, uncond: Tensor, batch: int, scale: float,
                  form: str) -> Callable[[Tensor, Tensor], Tensor]:
    """``(x, t) -> cfg(eps(x, t, uncond), eps(x, t, cond))`` for batches of ``batch``: one
    model call on ``[uncond..., cond...]`` of size 2B, float32 out (the prior's DDIM sampling
    and SDEdit)."""
    c_in = torch.cat([_expand(uncond, batch), _expand(cond, batch)])

    def fn(x: Tensor, t: Tensor) -> Tensor:
        e_u, e_c = eps_model(torch.cat([x, x]), torch.cat([t, t]), c_in).float().chunk(2)
        return cfg(e_u, e_c, scale, form)

    return fn


def score_distillation(
    latents: Tensor,
    eps_model: EpsFn,
    alphas_cumprod: Tensor,
    cond: Tensor,
    uncond: Tensor,
    config: SDSConfig,
    step: int,
    generator: torch.Generator | None = None,
) -> GuidanceOutput:
    """One SDS evaluation on ``latents`` (B, C, h, w) (differentiable).

    ``eps_model(x_t, t, c)`` predicts noise (no gradients needed; it is called under
    ``torch.no_grad`` once on the batch ``[uncond..., cond...]`` of size 2B). ``alphas_cumprod``
    (T,) from the noise schedule; ``cond`` / ``uncond`` conditioning with leading dimension 1 or
    B. The noisy input is cast to ``latents.dtype``; everything after the model runs in float32.
    Returns ``loss = loss_scale * sds_loss(...)``.
    """
    batch = latents.shape[0]
    device = latents.device
    num_t = int(alphas_cumprod.shape[0])
    t_min, t_max = timestep_bounds(step, config, num_t)
    t = sample_timesteps(batch, t_min, t_max, generator, device)
    gen_device = generator.device if generator is not None else device
    noise = torch.randn(
        latents.shape, generator=generator, device=gen_device, dtype=torch.float32
    ).to(device)

    alpha_bar = alphas_cumprod.to(device=device, dtype=torch.float32)[t]
    a4 = alpha_bar.reshape(-1, *([1] * (latents.dim() - 1)))
    with torch.no_grad():
        x_t = a4.sqrt() * latents.detach().float() + (1.0 - a4).sqrt() * noise
        x_in = torch.cat([x_t, x_t]).to(latents.dtype)
        c_in = torch.cat([_expand(uncond, batch), _expand(cond, batch)])
        eps_pred = eps_model(x_in, torch.cat([t, t]), c_in).float()
    eps_uncond, eps_text = eps_pred.chunk(2)
    w = sds_weights(alpha_bar, config.weighting)
    if config.cfg_form == "csd":  # the class direction alone: no noise term to average out
        g = sds_grad(config.guidance_scale * (eps_text - eps_uncond), torch.zeros_like(noise), w)
    else:
        g = sds_grad(cfg(eps_uncond, eps_text, config.guidance_scale, config.cfg_form), noise, w)
    loss = _loss_from_grad(latents, g) * config.loss_scale
    grad_norm = float(g.norm()) * abs(config.loss_scale) / batch
    info = {
        "t_min": t_min,
        "t_max": t_max,
        "guidance_scale": config.guidance_scale,
        "cfg_form": config.cfg_form,
        "weighting": config.weighting,
        "loss_scale": config.loss_scale,
    }
    return GuidanceOutput(loss=loss, t=t, weight=w, grad_norm=grad_norm, info=info)
