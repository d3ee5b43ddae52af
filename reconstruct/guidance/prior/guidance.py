"""``PriorGuidance``: score distillation from the embedded prior (``--guidance prior``).

Same interface as the Stable Diffusion backend: normal maps (B, 3, H, W) in [0, 1] (for a prior
trained with ``--nearness``, ``nearness`` True: with the nearness map as a fourth) are resized
to the prior's resolution (area averaging, differentiable), mapped to [-1, 1] and passed to
:func:`reconstruct.guidance.sds.score_distillation` with the prior's UNet as the noise model,
the prompt vector as the condition and the empty-prompt vector as the unconditional input.
"""

from __future__ import annotations

import os

import torch
import torch.nn.functional as F  # noqa: N812 - the usual alias
from torch import Tensor

from reconstruct.guidance.base import GuidanceOutput
from reconstruct.guidance.config import SDSConfig, negative_prompt
from reconstruct.guidance.prior.diffusion import sdedit
from reconstruct.guidance.prior.model import PriorModel, load_prior
from reconstruct.guidance.sds import (
    fraction_timestep,
    guided_eps_fn,
    sample_timesteps,
    score_distillation,
)


def to_prior_input(images: Tensor, resolution: int) -> Tensor:
    """(B, C, H, W) in [0, 1] -> (B, C, resolution, resolution) in [-1, 1] (area resize)."""
    if images.shape[-1] != resolution or images.shape[-2] != resolution:
        images = F.interpolate(images, size=(resolution, resolution), mode="area")
    return images * 2.0 - 1.0


class PriorGuidance:
    """SDS with the embedded normal-map prior (CPU, float32)."""

    name = "prior"

    def __init__(self, weights: str | os.PathLike | None = None,
                 config: SDSConfig | None = None, model: PriorModel | None = None,
                 negative: str = "") -> None:
        """weights: a ``prior.pt`` (default: the shipped one); model: a ready model instead;
        negative: CFG's unconditional prompt (``{prompt}``: the object's prompt)."""
        self.negative = negative
        self.model = model.eval() if model is not None else load_prior(weights)
        self.model.requires_grad_(False)
        self.nearness = self.model.config.nearness  # the views carry a fourth channel
        self.config = config or SDSConfig.preset("cpu-fast")
        self._cond: dict[str, Tensor] = {}

    def embedding(self, prompt: str) -> Tensor:
        """(1, D) prompt vector (cached)."""
        if prompt not in self._cond:
            with torch.no_grad():
                self._cond[prompt] = self.model.embed([prompt])
        return self._cond[prompt]

    def __call__(self, images: Tensor, prompt: str, step: int,
                 generator: torch.Generator | None = None) -> GuidanceOutput:
        x = to_prior_input(images.float(), self.model.config.resolution)
        negative = negative_prompt(self.negative, prompt)
        out = score_distillation(x, self.model, self.model.alphas_cumprod,
                                 self.embedding(prompt), self.embedding(negative), self.config,
                                 step, generator)
        out.info["unknown_words"] = self.model.vocab.unknown(f"{prompt} {negative}")
        return out

    def edit(self, images: Tensor, prompt: str, t: tuple[float, float], steps: int,
             generator: torch.Generator, scale: float = 1.5) -> Tensor:
        """SDEdit of ``images`` (B, C, H, W) in [0, 1]: each noised to a timestep uniform in
        the fraction range ``t`` (drawn first from ``generator``, then the noise) and denoised
        in ``steps`` DDIM steps under the prompt (standard CFG ``scale``, this backend's
        negative prompt); the same shape and range as ``images``."""
        x = to_prior_input(images.detach().float(), self.model.config.resolution)
        num_t = int(self.model.alphas_cumprod.shape[0])
        tt = sample_timesteps(len(x), fraction_timestep(t[0], num_t),
                              fraction_timestep(t[1], num_t), generator)
        noise = torch.randn(x.shape, generator=generator)
        eps_fn = guided_eps_fn(self.model, self.embedding(prompt),
                               self.embedding(negative_prompt(self.negative, prompt)), len(x),
                               scale, "standard")
        out = sdedit(x, tt, noise, eps_fn, self.model.alphas_cumprod, steps)
        out = (out + 1.0) / 2.0
        if out.shape[-2:] != images.shape[-2:]:
            out = F.interpolate(out, size=images.shape[-2:], mode="bilinear")
        return out
