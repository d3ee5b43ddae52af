"""The DeepSDF auto-decoder (CPU-sized) and its shipped weights (assets/touchsdf/<category>.npz).

f(z, x): code z (latent_dim,) and a point x (3,) in the normalised frame -> SDF (normalised
units, negative inside). Fully connected ReLU layers with weight norm while training; the
input [z, x] is re-concatenated at ``skip_layer``; a linear output layer.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import Tensor, nn
from torch.nn.utils.parametrizations import weight_norm

from reconstruct.files import written_atomically
from reconstruct.methods.touchsdf.config import DecoderConfig
from tactbench.assets import assets_dir
from tactbench.errors import TactbenchError


class Decoder(nn.Module):
    """DeepSDF decoder; ``use_weight_norm`` for training, plain layers for inference."""

    def __init__(self, config: DecoderConfig, use_weight_norm: bool = True) -> None:
        super().__init__()
        self.config = config
        d_in = config.latent_dim + 3
        layers = []
        d = d_in
        for i in range(config.n_layers):
            if i == config.skip_layer:
                d += d_in
            d_out = 1 if i == config.n_layers - 1 else config.hidden
            lin = nn.Linear(d, d_out)
            if use_weight_norm and i < config.n_layers - 1:
                lin = weight_norm(lin)
            layers.append(lin)
            d = d_out
        self.layers = nn.ModuleList(layers)

    def forward(self, z: Tensor, x: Tensor) -> Tensor:
        """z (N, L) or (L,), x (N, 3) -> (N,) SDF."""
        if z.dim() == 1:
            z = z.expand(x.shape[0], -1)
        inp = torch.cat([z, x], dim=1)
        h = inp
        last = len(self.layers) - 1
        for i, layer in enumerate(self.layers):
            if i == self.config.skip_layer:
                h = torch.cat([h, inp], dim=1)
            h = layer(h)
            if i < last:
                h = torch.relu(h)
        return h[:, 0]

    def plain_state(self) -> dict[str, np.ndarray]:
        """Weights with weight norm folded in: {"w0", "b0", ...} float32 arrays."""
        out = {}
        with torch.no_grad():
            for i, layer in enumerate(self.layers):
                out[f"w{i}"] = layer.weight.detach().cpu().numpy().astype(np.float32)
                out[f"b{i}"] = layer.bias.detach().cpu().numpy().astype(np.float32)
        return out

    @classmethod
    def from_plain_state(cls, config: DecoderConfig, state: dict[str, np.ndarray]) -> Decoder:
        """Inference decoder (no weight norm) from :meth:`plain_state` arrays."""
        dec = cls(config, use_weight_norm=False)
        with torch.no_grad():
            for i, layer in enumerate(dec.layers):
                w = torch.as_tensor(np.asarray(state[f"w{i}"], dtype=np.float32))
                b = torch.as_tensor(np.asarray(state[f"b{i}"], dtype=np.float32))
                if w.shape != layer.weight.shape or b.shape != layer.bias.shape:
                    raise TactbenchError(
                        f"touchsdf weights do not match the decoder config (layer {i}: "
                        f"{tuple(w.shape)} vs {tuple(layer.weight.shape)}); retrain them with "
                        "`tactbench baseline train touchsdf`"
                    )
                layer.weight.copy_(w)
                layer.bias.copy_(b)
        dec.eval()
        for p in dec.parameters():
            p.requires_grad_(False)
        return dec


def weights_dir() -> Path:
    """``$TACTBENCH_ASSETS/touchsdf`` or the repo's ``assets/touchsdf``."""
    return assets_dir() / "touchsdf"


@dataclass(frozen=True, eq=False)
class TrainedModel:
    """A category's decoder with its training codes (S, L) and their mean (L,)."""

    category: str
    decoder: Decoder
    codes: np.ndarray
    mean_code: np.ndarray
    seeds: np.ndarray


def save_model(path: Path, decoder: Decoder, codes: np.ndarray, seeds: list[int],
               dtype: str = "float32") -> None:
    """Write decoder (weight norm folded), codes and seeds to ``path`` (.npz)."""
    arrays = {k: v.astype(dtype) for k, v in decoder.plain_state().items()}
    arrays["codes"] = np.asarray(codes, dtype=np.float32).astype(dtype)
    arrays["seeds"] = np.asarray(seeds, dtype=np.int64)
    arrays["decoder_config"] = np.array(json.dumps(decoder.config.__dict__))
    with written_atomically(path, ".npz") as tmp:
        np.savez_compressed(tmp, **arrays)


def load_model(category: str, folder: Path | None = None) -> TrainedModel:
    """The shipped (or ``folder``'s) model of ``category``; TactbenchError names the fix."""
    folder = Path(folder) if folder is not None else weights_dir()
    path = folder / f"{category}.npz"
    if not path.is_file():
        raise TactbenchError(
            f"no touchsdf weights for category '{category}' in {folder}; train them with "
            f"`tactbench baseline train touchsdf --categories {category}`"
        )
    try:
        with np.load(path) as f:
            state = {k: f[k] for k in f.files}
        config = DecoderConfig(**json.loads(str(state["decoder_config"])))
    except (OSError, KeyError, ValueError, TypeError):
        raise TactbenchError(
            f"touchsdf weights {path} are unreadable; retrain them with "
            f"`tactbench baseline train touchsdf --categories {category}`"
        ) from None
    codes = state["codes"].astype(np.float32)
    return TrainedModel(category, Decoder.from_plain_state(config, state), codes,
                        codes.mean(axis=0), state["seeds"])
