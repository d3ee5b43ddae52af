"""The embedded shape prior: a small text-conditioned normal-map diffusion model.

``data`` renders its training set, ``text`` / ``unet`` / ``model`` define it, ``diffusion`` holds
the noise schedule, loss and sampler, ``train`` trains it and ``guidance`` turns it into an SDS
backend (:class:`PriorGuidance`). Importing this package does not import Open3D (``data`` does).
"""

from reconstruct.guidance.prior.diffusion import (
    add_noise,
    ddim_sample,
    ddim_step,
    denoising_loss,
    linear_alphas_cumprod,
    sdedit,
)
from reconstruct.guidance.prior.guidance import PriorGuidance, to_prior_input
from reconstruct.guidance.prior.model import (
    PriorConfig,
    PriorModel,
    default_weights,
    load_prior,
    save_prior,
)
from reconstruct.guidance.prior.text import TextEncoder, Vocabulary, words
from reconstruct.guidance.prior.unet import UNet, UNetConfig

__all__ = [
    "PriorConfig",
    "PriorGuidance",
    "PriorModel",
    "TextEncoder",
    "UNet",
    "UNetConfig",
    "Vocabulary",
    "add_noise",
    "ddim_sample",
    "ddim_step",
    "default_weights",
    "denoising_loss",
    "linear_alphas_cumprod",
    "load_prior",
    "save_prior",
    "sdedit",
    "to_prior_input",
    "words",
]
