"""Guidance for reconstruction: score distillation (SDS) on rendered normal maps.

Backends share one interface (:class:`Guidance`): ``guidance(images, prompt, step, generator)``
with ``images`` (B, 3, H, W) in [0, 1] returns a :class:`GuidanceOutput` whose ``loss`` has the
gradient ``w(t) (eps_hat - eps) / B`` w.r.t. the backend's latents. ``make_guidance`` builds one
by name: ``"none"`` (:class:`NoGuidance`) or ``"sd"`` (:class:`StableDiffusionGuidance`, needs the
``sd`` extra and a model folder) or ``"prior"`` (:class:`reconstruct.guidance.prior.PriorGuidance`,
the embedded normal-map prior trained by ``tactbench prior train``).

``stable_diffusion`` imports diffusers only when a backend is built, so importing this package
never needs the ``sd`` extra.
"""

from __future__ import annotations

from typing import Any

from reconstruct.guidance.base import EpsModel, Guidance, GuidanceOutput
from reconstruct.guidance.config import (
    BACKENDS,
    CFG_FORMS,
    WEIGHTINGS,
    GuidanceConfig,
    SDSConfig,
    ViewConfig,
)
from reconstruct.guidance.none import NoGuidance
from reconstruct.guidance.sds import (
    anneal_fraction,
    cfg,
    guided_eps_fn,
    sample_timesteps,
    score_distillation,
    sds_grad,
    sds_loss,
    sds_weights,
    timestep_bounds,
)
from reconstruct.guidance.stable_diffusion import (
    SDComponents,
    StableDiffusionGuidance,
    load_sd_components,
)
from tactbench.errors import TactbenchError

__all__ = [
    "BACKENDS",
    "CFG_FORMS",
    "WEIGHTINGS",
    "EpsModel",
    "Guidance",
    "GuidanceConfig",
    "GuidanceOutput",
    "NoGuidance",
    "SDComponents",
    "SDSConfig",
    "StableDiffusionGuidance",
    "ViewConfig",
    "anneal_fraction",
    "build_guidance",
    "cfg",
    "guided_eps_fn",
    "load_sd_components",
    "make_guidance",
    "sample_timesteps",
    "score_distillation",
    "sds_grad",
    "sds_loss",
    "sds_weights",
    "timestep_bounds",
]


def make_guidance(name: str, **kwargs: Any) -> Guidance:
    """Build a guidance backend by name.

    ``"none"``: :class:`NoGuidance` (no arguments). ``"sd"``: :class:`StableDiffusionGuidance`
    with ``kwargs`` (``model`` or its alias ``sd_model``: the ``--sd-model`` folder; ``config``,
    ``device``, ``dtype``, ``resolution``, ``allow_download``, ...). ``"prior"``: the embedded
    prior with ``kwargs`` ``weights`` (default: the shipped ``assets/prior/prior.pt``),
    ``config``, ``model``.
    """
    if name == "none":
        return NoGuidance()
    if name == "sd":
        if "sd_model" in kwargs:
            kwargs["model"] = kwargs.pop("sd_model")
        if kwargs.get("model") is None and kwargs.get("components") is None:
            raise TactbenchError(
                "--guidance sd needs --sd-model DIR, a local diffusers Stable Diffusion folder "
                "(e.g. a copy of stabilityai/stable-diffusion-2-1-base)"
            )
        return StableDiffusionGuidance(**kwargs)
    if name == "prior":
        from reconstruct.guidance.prior.guidance import PriorGuidance

        return PriorGuidance(**kwargs)
    raise TactbenchError(f"unknown guidance {name!r}; use one of: {', '.join(BACKENDS)}")


def build_guidance(config: GuidanceConfig) -> Guidance:
    """The backend that ``config`` names (its files, resolution and SDS schedule)."""
    if config.backend == "sd":
        return make_guidance("sd", sd_model=config.sd_model, resolution=config.sd_resolution,
                             config=config.sds, negative_prompt=config.negative)
    if config.backend == "prior":
        return make_guidance("prior", weights=config.prior_weights, config=config.sds,
                             negative=config.negative)
    return make_guidance("none")
