"""The perception U-Net: tactile image -> height, normal and contact mask.

The image is average pooled by ``pool`` (the gel's blur makes the signal smooth), an encoder
halves the resolution at each level after the first, and one decoder per entry of ``heads``
(skip connections from the encoder) climbs back ``len(decoder)`` levels; 1x1 heads give the
five outputs there (height, normal, mask logit), upsampled bilinearly to the full resolution.
Input channels (``input_channels``): the image and its difference from the no-contact frame,
plus the pixel position (the optics' colour change depends on it). This float network is
what is trained; inference runs its integer program (``integer_unet.py``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F  # noqa: N812 - the usual name

DIFF_SCALE = 1.0 / 64.0  # grey levels -> network units of the colour change


@dataclass(frozen=True)
class UNetConfig:
    """Shape of the network.

    Attributes:
        pool: average pooling of the image before the first level (pixels per side).
        encoder: channels of the encoder levels (each level halves the resolution after the
            first).
        decoder: channels of the decoder levels, coarse to fine (one per skip it takes, at
            most one fewer than the encoder levels); the heads sit at the finest.
        heads: output channels of each decoder (they sum to 5: height, normal, mask logit):
            (5,) one decoder for all, (1, 3, 1) one per output.
    """

    pool: int = 2
    encoder: tuple[int, ...] = (16, 32, 64, 96)
    decoder: tuple[int, ...] = (32, 16, 16)
    heads: tuple[int, ...] = (1, 3, 1)

    def __post_init__(self) -> None:
        if not 1 <= len(self.decoder) < len(self.encoder) or self.pool < 1:
            raise ValueError("the decoder needs 1 to len(encoder) - 1 levels, pool >= 1")
        if sum(self.heads) != 5 or min(self.heads) < 1:
            raise ValueError("the decoders' outputs must sum to 5 channels")

    @property
    def out_stride(self) -> int:
        """Image pixels per side of one head pixel."""
        return self.pool * 2 ** (len(self.encoder) - 1 - len(self.decoder))

    @property
    def multiple(self) -> int:
        """Image sides must be multiples of this (every level halves exactly)."""
        return self.pool * 2 ** (len(self.encoder) - 1)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> UNetConfig:
        return cls(int(d["pool"]), tuple(d["encoder"]), tuple(d["decoder"]),
                   tuple(d["heads"]))


NETS = {
    "wide": UNetConfig(),  # a decoder per output: the teacher the fast network is distilled from
    "fast": UNetConfig(encoder=(12, 24, 48, 64), decoder=(32, 24), heads=(5,)),  # shipped
}
"""Named network shapes of ``tactbench perception train --profile``."""


def _conv(c_in: int, c_out: int, stride: int = 1) -> list[nn.Module]:
    return [nn.Conv2d(c_in, c_out, 3, stride, 1, bias=False), nn.BatchNorm2d(c_out),
            nn.ReLU(True)]


class TactileUNet(nn.Module):
    """(B, 8, H, W) input channels -> (B, 5, H, W): height (mm), normal (3, unit), mask logit.

    ``encoder[i]`` and ``decoders[d][i]`` are Sequential (conv, batch norm, ReLU) x 2 or 1,
    ``heads[d]`` the 1x1 output convolutions; the integer program (``integer_unet.py``) is
    made from exactly these modules."""

    def __init__(self, config: UNetConfig) -> None:
        super().__init__()
        self.config = config
        enc, dec = config.encoder, config.decoder
        self.encoder = nn.ModuleList(
            nn.Sequential(*_conv(c_in, c, 1 if i == 0 else 2), *_conv(c, c))
            for i, (c_in, c) in enumerate(zip((8, *enc[:-1]), enc, strict=True)))
        skips = enc[-2::-1][:len(dec)]
        self.decoders = nn.ModuleList(
            nn.ModuleList(nn.Sequential(*_conv(i + s, c))
                          for i, s, c in zip((enc[-1], *dec[:-1]), skips, dec, strict=True))
            for _ in config.heads)
        self.heads = nn.ModuleList(nn.Conv2d(dec[-1], n, 1) for n in config.heads)

    def raw(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 5, H / out_stride, W / out_stride) head output before the final upsampling."""
        feats, h = [], F.avg_pool2d(x, self.config.pool)
        for level in self.encoder:
            h = level(h)
            feats.append(h)
        outs = []
        for decoder, head in zip(self.decoders, self.heads, strict=True):
            y = feats[-1]
            for level, skip in zip(decoder, feats[-2::-1], strict=False):
                y = F.interpolate(y, size=skip.shape[-2:], mode="bilinear", align_corners=False)
                y = level(torch.cat([y, skip], 1))
            outs.append(head(y))
        return torch.cat(outs, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = F.interpolate(self.raw(x), size=x.shape[-2:], mode="bilinear",
                            align_corners=False)
        normal = F.normalize(out[:, 1:4], dim=1)
        return torch.cat([F.softplus(out[:, :1]), normal, out[:, 4:]], 1)


def input_channels(rgb: np.ndarray, no_contact: np.ndarray) -> torch.Tensor:
    """(K, 8, H, W) float32 network input from (K, H, W, 3) images and the (H, W, 3) frame.

    Channels: image / 255 - 0.5 (3), (image - no-contact frame) / 64 (3), column and row
    position in [-1, 1] (2).
    """
    img = torch.from_numpy(np.ascontiguousarray(rgb)).float().permute(0, 3, 1, 2)
    ref = torch.from_numpy(np.ascontiguousarray(no_contact)).float().permute(2, 0, 1)[None]
    k, _, h, w = img.shape
    ys = _positions(h).view(1, 1, h, 1).expand(k, 1, h, w)
    xs = _positions(w).view(1, 1, 1, w).expand(k, 1, h, w)
    return torch.cat([img / 255.0 - 0.5, (img - ref) * DIFF_SCALE, xs, ys], 1)


def _positions(n: int) -> torch.Tensor:
    """n float32 positions from -1 to 1 (correctly rounded, the same on every CPU)."""
    return torch.from_numpy((np.arange(n) * (2.0 / max(n - 1, 1)) - 1.0).astype(np.float32))
