"""Guidance interface: the output record and the protocols backends implement.

A guidance backend turns rendered normal maps into a score-distillation (SDS) loss. Normal maps
follow the reconstruction contract: ``(B, 3, H, W)`` float32 in ``[0, 1]``, camera-frame OpenGL
normals mapped ``rgb = (n + 1) / 2`` and composited over white by the rendered opacity.

The gradient of the returned loss with respect to the backend's latents (for Stable Diffusion the
VAE latents of the 512x512 resized images; for a pixel-space prior the images) is
``loss_scale * w(t) * (eps_hat - eps) / B`` where ``eps`` is the injected noise, ``eps_hat`` the
classifier-free-guided prediction and ``w`` the weighting (see :mod:`reconstruct.guidance.sds`).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Protocol, runtime_checkable

import torch
from torch import Tensor


@dataclasses.dataclass(frozen=True, eq=False)
class GuidanceOutput:
    """One SDS evaluation.

    Attributes:
        loss: scalar tensor; backpropagate it (its gradient w.r.t. the latents is
            ``loss_scale * w (eps_hat - eps) / B``).
        t: (B,) long, the sampled timesteps.
        weight: (B,) float32, ``w(t)``.
        grad_norm: L2 norm of that gradient over the whole batch (the gradient of ``loss``
            w.r.t. the latents), for gradient-ratio guards and logging.
        info: plain values for logging (``t_min``, ``t_max``, ``guidance_scale``, ...).
    """

    loss: Tensor
    t: Tensor
    weight: Tensor
    grad_norm: float
    info: dict[str, Any] = dataclasses.field(default_factory=dict)


@runtime_checkable
class Guidance(Protocol):
    """A guidance backend: ``name`` and a call from normal maps to an SDS loss."""

    name: str

    def __call__(
        self,
        images: Tensor,
        prompt: str,
        step: int,
        generator: torch.Generator | None = None,
    ) -> GuidanceOutput:
        """``images`` (B, 3, H, W) in [0, 1] (differentiable), ``step`` the optimisation step
        (drives the timestep annealing), ``generator`` seeds every random draw."""
        ...


@runtime_checkable
class EpsModel(Protocol):
    """A noise-prediction network, as :func:`reconstruct.guidance.sds.score_distillation` calls it.

    ``x_t`` (N, C, h, w) noisy latents (or images), ``t`` (N,) long timesteps, ``cond`` (N, ...)
    conditioning (text embeddings, class ids, ...) -> predicted noise, same shape as ``x_t``.
    Called without gradients.
    """

    def __call__(self, x_t: Tensor, t: Tensor, cond: Tensor) -> Tensor: ...
