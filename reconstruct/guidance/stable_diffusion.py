"""Stable Diffusion SDS backend (diffusers), as in TouchAnything: SD 2.1 base on VAE latents.

``StableDiffusionGuidance(model)`` loads the five components of a diffusers export
(``unet/``, ``vae/``, ``text_encoder/``, ``tokenizer/``, ``scheduler/``) from a local folder or,
only when ``allow_download=True``, from a Hugging Face hub id (e.g.
``stabilityai/stable-diffusion-2-1-base``). A call resizes the normal maps to ``resolution``
(512), maps them to [-1, 1], encodes them with the VAE (a sample of the latent distribution,
times the VAE scaling factor), and runs :func:`reconstruct.guidance.sds.score_distillation` with
the UNet as the noise model and the DDPM schedule's ``alphas_cumprod``. fp16 on CUDA, fp32 on CPU.

Random draws, all from the call's ``generator``, in this order: the VAE latent sample (when
``sample_latents``), the timesteps, the noise.
"""

from __future__ import annotations

import dataclasses
import importlib.util
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor

from reconstruct.guidance.base import GuidanceOutput
from reconstruct.guidance.config import SDSConfig, negative_prompt
from reconstruct.guidance.sds import score_distillation
from tactbench.errors import TactbenchError

SUBFOLDERS = ("unet", "vae", "text_encoder", "tokenizer", "scheduler")
PAPER_MODEL = "stabilityai/stable-diffusion-2-1-base"
_FOLDER_HINT = (
    "pass --sd-model DIR, a local diffusers folder with unet/ vae/ text_encoder/ tokenizer/ "
    f"scheduler/ (e.g. a copy of {PAPER_MODEL})"
)


@dataclasses.dataclass(frozen=True)
class SDComponents:
    """The diffusers/transformers objects the backend uses (inject tiny ones in tests).

    ``tokenizer(list[str], padding="max_length", max_length=..., truncation=True,
    return_tensors="pt").input_ids`` and ``text_encoder(ids)[0]`` (B, L, D) as in transformers'
    CLIP; ``scheduler`` needs ``alphas_cumprod`` and ``config.num_train_timesteps``.
    """

    unet: Any
    vae: Any
    text_encoder: Any
    tokenizer: Any
    scheduler: Any


def require_diffusers() -> None:
    """TactbenchError (one line) when diffusers or transformers is not installed."""
    missing = [m for m in ("diffusers", "transformers") if importlib.util.find_spec(m) is None]
    if missing:
        raise TactbenchError(
            f"Stable Diffusion guidance needs {' and '.join(missing)}; "
            "install them with `pip install -e .[sd]`"
        )


def _one_line(exc: BaseException, limit: int = 200) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _looks_like_path(model: str) -> bool:
    """A folder the user meant (absolute, relative with ./ or ~, or more than one '/')."""
    return model.startswith(("/", ".", "~")) or model.count("/") > 1 or "\\" in model


def load_sd_components(
    model: str | Path, allow_download: bool = False, dtype: torch.dtype | None = None
) -> SDComponents:
    """Load a diffusers Stable Diffusion export from a folder or (if allowed) the hub.

    Without ``allow_download`` only local files are read (a folder, or a hub id already in the
    local Hugging Face cache). ``dtype`` is applied at load time to the UNet and VAE (diffusers'
    ``torch_dtype``); the text encoder loads in its stored dtype. Every failure is one
    TactbenchError line naming the folder option.
    """
    require_diffusers()
    from diffusers import AutoencoderKL, DDPMScheduler, UNet2DConditionModel
    from transformers import CLIPTextModel, CLIPTokenizer

    name = str(model).strip()
    path = Path(name).expanduser()
    from_hub = False
    if not name:
        raise TactbenchError(f"no Stable Diffusion model given; {_FOLDER_HINT}")
    if path.is_dir():
        missing = [s for s in SUBFOLDERS if not (path / s).is_dir()]
        if missing:
            raise TactbenchError(
                f"Stable Diffusion folder '{name}' lacks {', '.join(m + '/' for m in missing)}; "
                f"{_FOLDER_HINT}"
            )
        source = str(path)
    elif path.exists():
        raise TactbenchError(
            f"Stable Diffusion model '{name}' is a file, not a folder; {_FOLDER_HINT}"
        )
    elif _looks_like_path(name):
        raise TactbenchError(f"Stable Diffusion model folder '{name}' not found; {_FOLDER_HINT}")
    else:  # a hub id: from the local cache, or downloaded when allowed
        source, from_hub = name, True
    loaders = {
        "unet": UNet2DConditionModel,
        "vae": AutoencoderKL,
        "text_encoder": CLIPTextModel,
        "tokenizer": CLIPTokenizer,
        "scheduler": DDPMScheduler,
    }
    parts = {}
    for sub, cls in loaders.items():
        try:
            extra = {"torch_dtype": dtype} if dtype is not None and sub in ("unet", "vae") else {}
            parts[sub] = cls.from_pretrained(
                source, subfolder=sub, local_files_only=not allow_download, **extra
            )
        except Exception as exc:  # diffusers/transformers/hub raise many types; report one line
            if from_hub and not allow_download:
                raise TactbenchError(
                    f"Stable Diffusion model '{name}' is not a local folder and not in the local "
                    f"Hugging Face cache (downloads are off); {_FOLDER_HINT}"
                ) from exc
            raise TactbenchError(
                f"could not load Stable Diffusion {sub} from '{name}' ({_one_line(exc)}); "
                f"{_FOLDER_HINT}"
            ) from exc
    return SDComponents(**parts)


class StableDiffusionGuidance:
    """SDS with a Stable Diffusion model (see the module docstring).

    Args:
        model: local diffusers folder or hub id (the CLI's ``--sd-model``); may be None when
            ``components`` is given.
        config: SDS settings (default: the paper's, :class:`SDSConfig`).
        device: default CUDA when available, else CPU.
        dtype: default float16 on CUDA, float32 elsewhere.
        resolution: side the normal maps are resized to before the VAE (paper: 512).
        sample_latents: encode with a sample of the VAE's latent distribution (threestudio)
            rather than its mean.
        negative_prompt: the unconditional prompt for CFG (threestudio: "").
        allow_download: let diffusers fetch ``model`` from the hub (off: local files only).
        components: pre-built :class:`SDComponents` (tests; skips loading).
    """

    name = "sd"

    def __init__(
        self,
        model: str | Path | None = None,
        config: SDSConfig | None = None,
        *,
        device: torch.device | str | None = None,
        dtype: torch.dtype | None = None,
        resolution: int = 512,
        sample_latents: bool = True,
        negative_prompt: str = "",
        allow_download: bool = False,
        components: SDComponents | None = None,
    ) -> None:
        require_diffusers()
        self.config = config if config is not None else SDSConfig()
        self.device = torch.device(
            device if device is not None else ("cuda" if torch.cuda.is_available() else "cpu")
        )
        self.dtype = dtype or (torch.float16 if self.device.type == "cuda" else torch.float32)
        if components is None:
            if model is None:
                raise TactbenchError(f"Stable Diffusion guidance needs a model; {_FOLDER_HINT}")
            components = load_sd_components(model, allow_download=allow_download, dtype=self.dtype)
        self.resolution = int(resolution)
        self.sample_latents = sample_latents
        self.negative_prompt = negative_prompt
        self.unet = self._place(components.unet)
        self.vae = self._place(components.vae)
        self.text_encoder = self._place(components.text_encoder)
        self.tokenizer = components.tokenizer
        self.scheduler = components.scheduler
        self.alphas_cumprod = self.scheduler.alphas_cumprod.to(self.device, torch.float32)
        self.prediction_type = getattr(self.scheduler.config, "prediction_type", "epsilon")
        if self.prediction_type not in ("epsilon", "v_prediction"):
            raise TactbenchError(
                f"Stable Diffusion scheduler predicts {self.prediction_type!r}; SDS needs an "
                "'epsilon' or 'v_prediction' model (the paper uses SD 2.1 base, epsilon)"
            )
        factor = 2 ** (len(self.vae.config.block_out_channels) - 1)
        if self.resolution <= 0 or self.resolution % factor:
            raise TactbenchError(
                f"SD resolution {self.resolution} is not a positive multiple of the VAE's "
                f"downsampling factor {factor}; use e.g. 512"
            )
        self._embeddings: dict[str, tuple[Tensor, Tensor]] = {}

    def _place(self, module: Any) -> Any:
        """Move to the device, cast only when needed (diffusers warns on every dtype cast),
        eval mode, frozen. Modifies ``module`` in place, as ``nn.Module.to`` does."""
        module.to(device=self.device)
        if module.dtype != self.dtype:
            module.to(dtype=self.dtype)
        module.eval().requires_grad_(False)
        return module

    def prompt_embeddings(self, prompt: str) -> tuple[Tensor, Tensor]:
        """``(text, uncond)`` CLIP hidden states (1, L, D) for ``prompt`` (cached per prompt)."""
        if prompt not in self._embeddings:
            tok = self.tokenizer
            ids = tok(
                [prompt, negative_prompt(self.negative_prompt, prompt)],
                padding="max_length",
                max_length=tok.model_max_length,
                truncation=True,
                return_tensors="pt",
            ).input_ids.to(self.device)
            with torch.no_grad():
                hidden = self.text_encoder(ids)[0].to(self.dtype)
            self._embeddings[prompt] = (hidden[:1], hidden[1:2])
        return self._embeddings[prompt]

    def encode_images(self, images: Tensor, generator: torch.Generator | None = None) -> Tensor:
        """(B, 3, H, W) in [0, 1] -> VAE latents (B, 4, res/8, res/8) x scaling factor
        (differentiable w.r.t. ``images``)."""
        if images.dim() != 4 or images.shape[1] != 3:
            raise ValueError(f"expected normal maps (B, 3, H, W); got {tuple(images.shape)}")
        x = images.to(device=self.device, dtype=torch.float32)
        if tuple(x.shape[-2:]) != (self.resolution, self.resolution):
            size = (self.resolution, self.resolution)
            x = F.interpolate(x, size, mode="bilinear", align_corners=False)
        x = (x * 2.0 - 1.0).to(self.dtype)
        dist = self.vae.encode(x).latent_dist
        z = dist.sample(generator) if self.sample_latents else dist.mode()
        shift = getattr(self.vae.config, "shift_factor", None) or 0.0
        return (z - shift) * self.vae.config.scaling_factor

    def _eps(self, x_t: Tensor, t: Tensor, cond: Tensor) -> Tensor:
        out = self.unet(x_t, t, encoder_hidden_states=cond).sample
        if self.prediction_type == "v_prediction":  # eps = sqrt(ab) v + sqrt(1 - ab) x_t
            ab = self.alphas_cumprod[t].reshape(-1, 1, 1, 1)
            out = ab.sqrt() * out.float() + (1.0 - ab).sqrt() * x_t.float()
        return out

    def latent_sds(
        self,
        latents: Tensor,
        prompt: str,
        step: int,
        generator: torch.Generator | None = None,
    ) -> GuidanceOutput:
        """SDS on given VAE latents (B, 4, h, w); gradient ``w (eps_hat - eps) / B`` w.r.t. them."""
        text, uncond = self.prompt_embeddings(prompt)
        return score_distillation(
            latents, self._eps, self.alphas_cumprod, text, uncond, self.config, step, generator
        )

    def __call__(
        self,
        images: Tensor,
        prompt: str,
        step: int,
        generator: torch.Generator | None = None,
    ) -> GuidanceOutput:
        """SDS loss of normal maps ``images`` (B, 3, H, W) in [0, 1] for ``prompt`` at ``step``."""
        latents = self.encode_images(images, generator)
        out = self.latent_sds(latents, prompt, step, generator)
        out.info.update(resolution=self.resolution, dtype=str(self.dtype).replace("torch.", ""))
        return out
