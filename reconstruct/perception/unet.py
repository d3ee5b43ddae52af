"""The multi-head U-Net of learned perception: tactile image -> height, normal and contact mask.

A shared encoder over the image at half resolution (2x2 average pooled: the gel's blur makes
the signal smooth, and it keeps a 240x320 image within ~50 ms on one core) and three decoders,
one per head, each with skip connections from the encoder; the heads are upsampled back to the
full resolution. Input channels (``input_channels``): the image and its difference from the
no-contact frame, plus the pixel position (the optics' colour change depends on it).
"""

from __future__ import annotations

import copy
from dataclasses import asdict, dataclass

import numpy as np
import torch
from scipy import ndimage
from torch import nn
from torch.nn import functional as F  # noqa: N812 - the usual name

from reconstruct.perception.base import GelGeometry, changed_pixels, check_images, rounded

DIFF_SCALE = 1.0 / 64.0  # grey levels -> network units of the colour change
# The mask's clean-up (chosen on the training objects held out, see docs/perception.md):
# a contact component must show colour change (at least EVIDENCE of its pixels changed by more
# than CHANGE grey levels, channel sum after a 5x5 box filter), else it is a guess (a flat
# contact looks like the background); of the rest, components smaller than MIN_COMPONENT of
# the largest are dropped; holes are filled.
EVIDENCE = 0.01
CHANGE = 15.0
MIN_COMPONENT = 0.25
# Inference runs in float64 with rounded outputs (base.rounded, the same on every CPU); it
# costs ~370 ms per image on one core instead of ~50 in float32 (float64 convolutions have no
# oneDNN kernels; batch 1 is fastest).


@dataclass(frozen=True)
class UNetConfig:
    """Shape of the network.

    Attributes:
        encoder: channels of the encoder levels (each level halves the resolution after the
            first, which runs at half the image resolution).
        decoder: channels of each decoder level, coarse to fine (one per encoder skip).
    """

    encoder: tuple[int, ...] = (16, 32, 64, 96)
    decoder: tuple[int, ...] = (32, 16, 16)

    def to_dict(self) -> dict:
        return asdict(self)


def _block(c_in: int, c_out: int, stride: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, 3, stride, 1, bias=False), nn.BatchNorm2d(c_out), nn.ReLU(True),
        nn.Conv2d(c_out, c_out, 3, 1, 1, bias=False), nn.BatchNorm2d(c_out), nn.ReLU(True),
    )


class _Decoder(nn.Module):
    def __init__(self, encoder: tuple[int, ...], decoder: tuple[int, ...], out: int) -> None:
        super().__init__()
        skips = encoder[-2::-1]
        ins = (encoder[-1], *decoder[:-1])
        self.levels = nn.ModuleList(
            nn.Sequential(nn.Conv2d(i + s, c, 3, 1, 1, bias=False), nn.BatchNorm2d(c),
                          nn.ReLU(True))
            for i, s, c in zip(ins, skips, decoder, strict=True)
        )
        self.head = nn.Conv2d(decoder[-1], out, 1)

    def forward(self, feats: list[torch.Tensor]) -> torch.Tensor:
        x = feats[-1]
        for level, skip in zip(self.levels, feats[-2::-1], strict=True):
            x = F.interpolate(x, size=skip.shape[-2:], mode="bilinear", align_corners=False)
            x = level(torch.cat([x, skip], 1))
        return self.head(x)


class TactileUNet(nn.Module):
    """(B, 8, H, W) input channels -> (B, 5, H, W): height (mm), normal (3, unit), mask logit."""

    def __init__(self, config: UNetConfig) -> None:
        super().__init__()
        if len(config.decoder) != len(config.encoder) - 1:
            raise ValueError("the decoder needs one level per encoder skip")
        enc = config.encoder
        self.encoder = nn.ModuleList(
            _block(c_in, c, 1 if i == 0 else 2)
            for i, (c_in, c) in enumerate(zip((8, *enc[:-1]), enc, strict=True))
        )
        self.height = _Decoder(enc, config.decoder, 1)
        self.normal = _Decoder(enc, config.decoder, 3)
        self.mask = _Decoder(enc, config.decoder, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        size = x.shape[-2:]
        feats, h = [], F.avg_pool2d(x, 2)
        for level in self.encoder:
            h = level(h)
            feats.append(h)
        heads = [self.height(feats), self.normal(feats), self.mask(feats)]
        out = F.interpolate(torch.cat(heads, 1), size=size, mode="bilinear", align_corners=False)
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


class UNetPerception:
    """Perception ``unet`` of one sensor: the network run on batches of images."""

    name = "unet"

    def __init__(self, model: TactileUNet, rows: int, cols: int, mask_logit: float = 0.0,
                 batch: int = 1) -> None:
        self.model = copy.deepcopy(model).double().eval()  # float64: see base.rounded
        self.rows, self.cols, self.batch = rows, cols, batch
        self.mask_logit = mask_logit  # contact where the mask head's logit exceeds this

    def __call__(self, rgb: np.ndarray, no_contact: np.ndarray) -> GelGeometry:
        check_images(rgb, no_contact, self.rows, self.cols)
        outs = []
        with torch.inference_mode():
            for i in range(0, len(rgb), self.batch):
                x = input_channels(rgb[i:i + self.batch], no_contact).double()
                outs.append(self.model(x))
        out = (torch.cat(outs) if outs else torch.zeros(0, 5, self.rows, self.cols)).numpy()
        mask = np.zeros((len(out), self.rows, self.cols), bool)
        for i, raw in enumerate(out[:, 4] > self.mask_logit):
            mask[i] = clean_mask(raw, changed_pixels(rgb[i], no_contact, CHANGE))
        height = np.where(mask, rounded(out[:, 0]) * np.float32(1e-3), 0).astype(np.float32)
        normal = rounded(out[:, 1:4].transpose(0, 2, 3, 1))
        return GelGeometry(height, mask, np.ascontiguousarray(normal))


def clean_mask(mask: np.ndarray, changed: np.ndarray, evidence: float = EVIDENCE,
               min_component: float = MIN_COMPONENT) -> np.ndarray:
    """The contact mask without unseen or small stray components, holes filled."""
    labels, n = ndimage.label(mask)
    if n == 0:
        return mask
    index = np.arange(1, n + 1)
    sizes = ndimage.sum(mask, labels, index)
    seen = ndimage.sum(changed, labels, index) >= evidence * sizes
    sizes = np.where(seen, sizes, 0)
    if not seen.any():
        return np.zeros_like(mask)
    return ndimage.binary_fill_holes(np.isin(labels, index[sizes >= min_component * sizes.max()]))
