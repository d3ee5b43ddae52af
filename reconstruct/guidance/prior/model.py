"""The embedded prior: vocabulary + text encoder + UNet + noise schedule, and its weight file.

Weight file (``torch.save`` of plain types, loadable with ``weights_only=True``):
``{"format": "tactbench-prior", "version": 1, "config": {...}, "vocab": [...],
"state_dict": {...}}``. The shipped one is ``assets/prior/prior.pt`` with ``manifest.json``
beside it (data, seeds, steps, loss, code version; written by ``tactbench prior train``).
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from reconstruct.files import written_atomically
from reconstruct.guidance.prior.diffusion import linear_alphas_cumprod
from reconstruct.guidance.prior.text import MAX_WORDS, TextEncoder, Vocabulary
from reconstruct.guidance.prior.unet import UNet, UNetConfig
from tactbench.assets import assets_dir
from tactbench.errors import TactbenchError

FORMAT, VERSION = "tactbench-prior", 1


@dataclass(frozen=True)
class PriorConfig:
    """Model settings. resolution: image side (px); text_dim / text_layers: text encoder width
    and depth; timesteps: length of the DDPM linear schedule."""

    resolution: int = 32
    unet: UNetConfig = field(default_factory=UNetConfig)
    text_dim: int = 128
    text_layers: int = 2
    timesteps: int = 1000

    @property
    def nearness(self) -> bool:
        """Whether the images carry the nearness channel besides the normal map (4 channels)."""
        return self.unet.image_channels == 4

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PriorConfig:
        u = dict(d["unet"])
        u["channels"] = tuple(u["channels"])
        return cls(**{**d, "unet": UNetConfig(**u)})


class PriorModel(nn.Module):
    """``embed(prompts)`` -> (B, D) prompt vectors; ``forward(x_t, t, cond)`` -> noise."""

    def __init__(self, config: PriorConfig, vocab: Vocabulary) -> None:
        super().__init__()
        self.config, self.vocab = config, vocab
        self.text = TextEncoder(len(vocab), config.text_dim, config.text_layers)
        self.unet = UNet(config.unet, config.text_dim)
        self.register_buffer("alphas_cumprod", linear_alphas_cumprod(config.timesteps),
                             persistent=False)

    def embed(self, prompts: list[str]) -> Tensor:
        """(B, text_dim) vectors of the prompts ("" gives the null vector)."""
        return self.text(self.vocab.encode(prompts, MAX_WORDS))

    def forward(self, x_t: Tensor, t: Tensor, cond: Tensor) -> Tensor:
        return self.unet(x_t, t, cond)


def default_weights() -> Path:
    """``assets/prior/prior.pt``."""
    return assets_dir() / "prior" / "prior.pt"


def save_prior(model: PriorModel, path: str | os.PathLike, extra: dict | None = None) -> None:
    """Write the weight file atomically (a ``.partial`` file renamed into place)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    blob = {"format": FORMAT, "version": VERSION, "config": model.config.to_dict(),
            "vocab": list(model.vocab.tokens),
            "state_dict": {k: v.detach().clone() for k, v in model.state_dict().items()},
            **(extra or {})}
    save_atomically(blob, path)


def save_atomically(obj: Any, path: Path) -> None:
    """``torch.save`` to a temporary file, then renamed into place (never half a file)."""
    with written_atomically(path) as tmp:
        torch.save(obj, tmp)


def load_prior(path: str | os.PathLike | None = None) -> PriorModel:
    """The prior in ``path`` (default: the shipped weights), in eval mode on the CPU."""
    path = Path(path) if path is not None else default_weights()
    if not path.is_file():
        raise TactbenchError(
            f"prior weights '{path}' not found; train them with `tactbench prior train` "
            "or pass --set guidance.prior_weights=FILE")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any unreadable file is the same user error
        raise TactbenchError(f"prior weights '{path}' are unreadable ({type(exc).__name__}); "
                             "retrain them with `tactbench prior train`") from None
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        raise TactbenchError(f"'{path}' is not a tactbench prior weight file; "
                             "pass the prior.pt written by `tactbench prior train`")
    if int(blob.get("version", 0)) > VERSION:
        raise TactbenchError(f"prior weights '{path}' are format version {blob['version']}, "
                             f"newer than this tactbench ({VERSION}); upgrade tactbench")
    model = PriorModel(PriorConfig.from_dict(blob["config"]), Vocabulary(tuple(blob["vocab"])))
    model.load_state_dict(blob["state_dict"])
    return model.eval()
