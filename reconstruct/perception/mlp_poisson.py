"""The real-sensor path: a per-pixel MLP from colour change and position to surface gradients
(Wang et al. 2021's GelSight recipe), then a fast Poisson integration into height.

Pixels whose colour differs from the no-contact frame by more than ``box_threshold`` grey
levels (summed over channels, after a 5x5 box filter) define the deformed region; its bounding
box, widened by ``box_margin`` pixels, is where the MLP predicts ``dh/dcol``, ``dh/drow`` and
where the gradients are integrated (height 0 on the box border). Both run on ``pool`` x
``pool`` blocks of pixels (the gel's blur makes the signal smooth); height and gradients are
upsampled bilinearly to the image. The MLP runs as an integer program (``integer.py``: the
same bits on every CPU). The contact mask is the height above ``mask_fraction`` of its maximum
(and above ``mask_min``); normals come from the gradients.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

from reconstruct.perception.base import GelGeometry, changed_pixels, check_images, rounded
from reconstruct.perception.integer import (
    activation_units,
    integer_weights,
    requantised,
    upsampled,
)
from reconstruct.perception.kernels import block_inputs
from reconstruct.perception.poisson import integrate_gradients, normals_from_gradients

DIFF_SCALE = 1.0 / 64.0


@dataclass(frozen=True)
class MLPPoissonConfig:
    """Settings of the perception (stored with its weights).

    Attributes:
        hidden: width of the MLP's two hidden layers.
        pool: pixels per side of the blocks the MLP and the integration run on.
        box_threshold: colour change (grey levels, channel sum) that marks a deformed pixel.
        box_margin: pixels added around the deformed region's bounding box.
        mask_fraction: contact = height above this fraction of the touch's maximum height.
        mask_min: and above this height, metres.
    """

    hidden: int = 64
    pool: int = 2
    box_threshold: float = 15.0
    box_margin: int = 12
    mask_fraction: float = 0.3
    mask_min: float = 1e-5

    def to_dict(self) -> dict:
        return asdict(self)


class GradientMLP(nn.Module):
    """(N, 5) features [dR, dG, dB scaled, col, row in [-1, 1]] -> (N, 2) [dh/dcol, dh/drow]."""

    def __init__(self, hidden: int) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Linear(5, hidden), nn.ReLU(), nn.Linear(hidden, hidden),
                                 nn.ReLU(), nn.Linear(hidden, 2))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


def block_integers(rgb: np.ndarray, no_contact: np.ndarray, pool: int) -> np.ndarray:
    """(H / pool, W / pool, 5) float32 integers: block sums of image - no-contact frame (3),
    2 x column - (W - 1) and 2 x row - (H - 1) (times pool, as the U-Net's inputs): the MLP's
    features in :func:`feature_units`."""
    sums = block_inputs(np.ascontiguousarray(rgb[None], np.uint8),
                        np.ascontiguousarray(no_contact, np.uint8), pool)
    return np.ascontiguousarray(sums[0, 3:].transpose(1, 2, 0))


def feature_units(rows: int, cols: int, pool: int) -> tuple[np.ndarray, np.ndarray]:
    """(5,) value of one feature integer (colour change / 64, position in [-1, 1], block
    means), and (5,) the largest magnitude each can take."""
    unit = np.array([DIFF_SCALE] * 3 + [1 / max(cols - 1, 1), 1 / max(rows - 1, 1)])
    return unit / pool ** 2, np.array([255.0] * 3 + [cols - 1, rows - 1]) * pool ** 2


def block_features(rgb: np.ndarray, no_contact: np.ndarray, pool: int) -> np.ndarray:
    """(H / pool, W / pool, 5) float32 MLP features of one image (training samples)."""
    unit, _ = feature_units(*rgb.shape[:2], pool)
    return (block_integers(rgb, no_contact, pool) * unit).astype(np.float32)


def block_gradients(gel: np.ndarray, pixel_size: float, pool: int) -> np.ndarray:
    """(H / pool, W / pool, 2) block means of the gel surface's central-difference gradients
    [dh/dcol, dh/drow] (dimensionless): the MLP's training targets."""
    gy, gx = np.gradient(gel.astype(np.float64) / pixel_size)
    h, w = gel.shape
    g = np.stack([gx, gy], -1).reshape(h // pool, pool, w // pool, pool, 2)
    return g.mean((1, 3))


@dataclass(frozen=True, eq=False)
class IntegerMLP:
    """The gradient MLP in integers for images of (rows, cols): ``weights`` (C_out, C_in)
    float32 integers; hidden layers requantised by ``scales``, ``offsets`` (C_out,); gradients
    = last sums * ``out_scale`` + ``out_offset`` (2,) float64."""

    rows: int
    cols: int
    weights: tuple[torch.Tensor, ...]
    scales: tuple[torch.Tensor, ...]
    offsets: tuple[torch.Tensor, ...]
    out_scale: np.ndarray
    out_offset: np.ndarray

    def __call__(self, q: torch.Tensor) -> np.ndarray:
        """(N, 2) float64 gradients of (N, 5) float32 feature integers."""
        for w, s, o in zip(self.weights[:-1], self.scales, self.offsets, strict=True):
            q = requantised(q @ w.T, s, o)
        acc = (q @ self.weights[-1].T).numpy().astype(np.float64)
        return acc * self.out_scale + self.out_offset

    def to_dict(self) -> dict:
        return {"rows": self.rows, "cols": self.cols, "weights": list(self.weights),
                "scales": list(self.scales), "offsets": list(self.offsets),
                "out_scale": torch.from_numpy(self.out_scale),
                "out_offset": torch.from_numpy(self.out_offset)}

    @classmethod
    def from_dict(cls, d: dict) -> IntegerMLP:
        return cls(int(d["rows"]), int(d["cols"]), tuple(d["weights"]), tuple(d["scales"]),
                   tuple(d["offsets"]), d["out_scale"].numpy(), d["out_offset"].numpy())


def integer_mlp(model: GradientMLP, features: np.ndarray, rows: int, cols: int,
                pool: int) -> IntegerMLP:
    """The integer program of ``model`` for (rows, cols) images; activation scales from the
    (N, 5) calibration ``features`` (training samples)."""
    layers = [m for m in model.net if isinstance(m, nn.Linear)]
    unit, bound = feature_units(rows, cols, pool)
    x = torch.from_numpy(features).double()
    weights, scales, offsets = [], [], []
    for layer in layers:
        w = layer.weight.detach().double()
        b = layer.bias.detach().double().numpy()
        q, scale = integer_weights(w.numpy() * unit[None], bound)
        weights.append(torch.from_numpy(q.astype(np.float32)))
        if layer is layers[-1]:
            return IntegerMLP(rows, cols, tuple(weights), tuple(scales), tuple(offsets),
                              scale, b)
        x = torch.relu(x @ w.T + torch.from_numpy(b))
        out = activation_units(x.T.numpy())
        scales.append(torch.from_numpy((scale / out).astype(np.float32)))
        offsets.append(torch.from_numpy((b / out).astype(np.float32)))
        unit, bound = out, np.full(len(out), 255.0)
    raise ValueError("the MLP has no layers")


def deformed_box(rgb: np.ndarray, no_contact: np.ndarray, config: MLPPoissonConfig
                 ) -> tuple[int, int, int, int] | None:
    """(r0, r1, c0, c1) in blocks of ``config.pool`` pixels of the region whose colour changed
    (widened by the margin), or None when nothing did."""
    hot = changed_pixels(rgb, no_contact, config.box_threshold)
    rows, cols = np.nonzero(hot)
    if len(rows) == 0:
        return None
    m, p = config.box_margin, config.pool
    h, w = hot.shape
    return (max(rows.min() - m, 0) // p, -(-min(rows.max() + m + 1, h) // p),
            max(cols.min() - m, 0) // p, -(-min(cols.max() + m + 1, w) // p))


class MLPPoisson:
    """Perception ``mlp-poisson`` of one sensor."""

    name = "mlp-poisson"

    def __init__(self, program: IntegerMLP, config: MLPPoissonConfig, pixel_size: float
                 ) -> None:
        self.program, self.config, self.pixel_size = program, config, pixel_size
        self.rows, self.cols = program.rows, program.cols

    def gradients(self, rgb: np.ndarray, no_contact: np.ndarray,
                  box: tuple[int, int, int, int]) -> tuple[np.ndarray, np.ndarray]:
        """Predicted (dh/dcol, dh/drow) over the blocks of ``box`` of one image
        (dimensionless)."""
        r0, r1, c0, c1 = box
        q = block_integers(rgb, no_contact, self.config.pool)[r0:r1, c0:c1]
        g = self.program(torch.from_numpy(np.ascontiguousarray(q).reshape(-1, 5)))
        g = rounded(g.reshape(r1 - r0, c1 - c0, 2)).astype(np.float64)
        return g[..., 0], g[..., 1]

    def __call__(self, rgb: np.ndarray, no_contact: np.ndarray) -> GelGeometry:
        check_images(rgb, no_contact, self.rows, self.cols)
        k, p = len(rgb), self.config.pool
        height = np.zeros((k, self.rows, self.cols), np.float32)
        normal = np.zeros((k, self.rows, self.cols, 3), np.float32)
        normal[..., 2] = -1.0
        for i in range(k):
            box = deformed_box(rgb[i], no_contact, self.config)
            if box is None:
                continue
            gx, gy = self.gradients(rgb[i], no_contact, box)
            h = np.maximum(integrate_gradients(gx * p, gy * p), 0)
            h, gx, gy = (upsampled(upsampled(a, p, 0), p, 1) / (2 * p) ** 2 for a in (h, gx, gy))
            win = (slice(box[0] * p, box[1] * p), slice(box[2] * p, box[3] * p))
            height[i][win] = rounded(h) * np.float32(self.pixel_size)
            normal[i][win] = normals_from_gradients(gx, gy)
        top = height.reshape(k, -1).max(axis=1) if k else np.zeros(0)
        cut = np.maximum(self.config.mask_fraction * top, self.config.mask_min)
        mask = height > cut[:, None, None].astype(np.float32)
        return GelGeometry(np.where(mask, height, 0).astype(np.float32), mask, normal)
