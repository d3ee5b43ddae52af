"""Guidance interface: the config, the output record and the protocols backends implement.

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
from typing import Any, ClassVar, Protocol, runtime_checkable

import torch
from torch import Tensor

from tactbench.errors import TactbenchError

CFG_FORMS = ("threestudio", "standard")
WEIGHTINGS = ("sds", "fantasia3d", "uniform")


@dataclasses.dataclass(frozen=True)
class GuidanceConfig:
    """Settings shared by every SDS backend (defaults: TouchAnything's public stage-1 config).

    Attributes:
        guidance_scale: classifier-free guidance scale ``s`` (paper: 35, in the threestudio form).
        cfg_form: ``"threestudio"``: ``eps_text + s * (eps_text - eps_uncond)`` (what the paper's
            threestudio code computes; equal to standard CFG with scale ``s + 1``), or
            ``"standard"``: ``eps_uncond + s * (eps_text - eps_uncond)``.
        weighting: ``w(t)`` as a function of ``alpha_bar = alphas_cumprod[t]``: ``"sds"``
            ``1 - alpha_bar``; ``"fantasia3d"`` ``sqrt(alpha_bar) * (1 - alpha_bar)``;
            ``"uniform"`` 1.
        min_step: (start, end) fraction of the training timesteps for the lowest sampled ``t``;
            linearly interpolated from start to end (threestudio's ``[0.05, 0.02]`` schedule).
        max_step: (start, end) fraction for the highest sampled ``t``, annealed the same way.
        anneal_steps: optimisation steps over which start moves to end (0: the end values from
            ``anneal_start`` on).
        anneal_start: step at which annealing begins (start values before it).
        loss_scale: factor on the returned loss (and so on its gradient). The method's own SDS
            weight (paper: 0.01) is applied by the method, not here; keep 1 unless a backend
            needs a fixed rescale.
    """

    guidance_scale: float = 35.0
    cfg_form: str = "threestudio"
    weighting: str = "fantasia3d"
    min_step: tuple[float, float] = (0.05, 0.02)
    max_step: tuple[float, float] = (0.50, 0.20)
    anneal_steps: int = 6000
    anneal_start: int = 0
    loss_scale: float = 1.0

    PROFILE_NAMES: ClassVar[tuple[str, ...]] = ("cpu-fast", "paper", "paper-stage2")

    def __post_init__(self) -> None:
        if self.cfg_form not in CFG_FORMS:
            raise TactbenchError(
                f"unknown cfg_form {self.cfg_form!r}; use one of: {', '.join(CFG_FORMS)}"
            )
        if self.weighting not in WEIGHTINGS:
            raise TactbenchError(
                f"unknown SDS weighting {self.weighting!r}; use one of: {', '.join(WEIGHTINGS)}"
            )
        if not self.guidance_scale >= 0.0:
            raise TactbenchError(
                f"guidance scale {self.guidance_scale} is negative; use a value >= 0 (paper: 35)"
            )
        for name in ("min_step", "max_step"):
            pair = getattr(self, name)
            if len(pair) != 2 or not all(0.0 <= float(v) <= 1.0 for v in pair):
                raise TactbenchError(
                    f"{name} {pair!r} must be two fractions in [0, 1] (start, end), "
                    "e.g. (0.05, 0.02)"
                )
        for i, label in ((0, "start"), (1, "end")):
            if self.min_step[i] > self.max_step[i]:
                raise TactbenchError(
                    f"min_step {self.min_step[i]} exceeds max_step {self.max_step[i]} at the "
                    f"{label} of annealing; make min_step <= max_step"
                )
        if self.anneal_steps < 0 or self.anneal_start < 0:
            raise TactbenchError("anneal_steps and anneal_start must be >= 0")

    @classmethod
    def profiles(cls) -> dict[str, GuidanceConfig]:
        """Named settings.

        * ``paper``: TouchAnything stage 1 (scale 35 threestudio form, fantasia3d weighting,
          t fraction 0.05 -> 0.02 and 0.50 -> 0.20 over 6000 steps).
        * ``paper-stage2``: the refinement stage, fixed t fraction in [0.02, 0.5].
        * ``cpu-fast``: what the CPU prototype with a small pixel-space prior found stable
          (PLATFORM.md): standard CFG 7.5, ``sds`` weighting, fixed t fraction [0.02, 0.5].
        * ``prior-cpu-fast``: ``cpu-fast`` with standard CFG 1.5, for the embedded prior, whose
          samples bloat at CFG >= 3 and whose SDS made bottles and mugs fatter at 7.5
          (docs/prior.md).
        """
        cpu_fast = cls(guidance_scale=7.5, cfg_form="standard", weighting="sds",
                       min_step=(0.02, 0.02), max_step=(0.5, 0.5), anneal_steps=0)
        return {
            "paper": cls(),
            "paper-stage2": cls(min_step=(0.02, 0.02), max_step=(0.5, 0.5), anneal_steps=0),
            "cpu-fast": cpu_fast,
            "prior-cpu-fast": dataclasses.replace(cpu_fast, guidance_scale=1.5),
        }

    @classmethod
    def profile(cls, name: str) -> GuidanceConfig:
        """The configuration called ``name`` (TactbenchError names the known ones)."""
        found = cls.profiles()
        if name not in found:
            raise TactbenchError(
                f"unknown guidance profile {name!r}; use one of: {', '.join(found)}"
            )
        return found[name]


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
