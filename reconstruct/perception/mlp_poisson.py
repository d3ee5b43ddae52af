"""The real-sensor path: a per-pixel MLP from colour change and position to surface gradients
(Wang et al. 2021's GelSight recipe), then a fast Poisson integration into height.

Pixels whose colour differs from the no-contact frame by more than ``box_threshold`` grey
levels (summed over channels, after a 5x5 box filter) define the deformed region; its bounding
box, widened by ``box_margin`` pixels, is where the MLP predicts ``dh/dcol``, ``dh/drow`` and
where the gradients are integrated (height 0 on the box border). The contact mask is the height
above ``mask_fraction`` of its maximum (and above ``mask_min``); normals come from the gradients.
"""

from __future__ import annotations

import copy
from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

from reconstruct.perception.base import GelGeometry, changed_pixels, check_images, rounded
from reconstruct.perception.poisson import integrate_gradients, normals_from_gradients

DIFF_SCALE = 1.0 / 64.0


@dataclass(frozen=True)
class MLPPoissonConfig:
    """Settings of the perception (stored with its weights).

    Attributes:
        hidden: width of the MLP's two hidden layers.
        box_threshold: colour change (grey levels, channel sum) that marks a deformed pixel.
        box_margin: pixels added around the deformed region's bounding box.
        mask_fraction: contact = height above this fraction of the touch's maximum height.
        mask_min: and above this height, metres.
    """

    hidden: int = 64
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


def pixel_features(rgb: np.ndarray, no_contact: np.ndarray) -> np.ndarray:
    """(H, W, 5) float32 MLP features of one image."""
    rows, cols = rgb.shape[:2]
    diff = (rgb.astype(np.float32) - no_contact.astype(np.float32)) * DIFF_SCALE
    ys, xs = np.meshgrid(np.linspace(-1, 1, rows, dtype=np.float32),
                         np.linspace(-1, 1, cols, dtype=np.float32), indexing="ij")
    return np.concatenate([diff, xs[..., None], ys[..., None]], axis=-1)


def deformed_box(rgb: np.ndarray, no_contact: np.ndarray,
                 config: MLPPoissonConfig) -> tuple[int, int, int, int] | None:
    """(r0, r1, c0, c1) of the region whose colour changed, or None when nothing did."""
    hot = changed_pixels(rgb, no_contact, config.box_threshold)
    rows, cols = np.nonzero(hot)
    if len(rows) == 0:
        return None
    m = config.box_margin
    h, w = hot.shape
    return (max(rows.min() - m, 0), min(rows.max() + m + 1, h),
            max(cols.min() - m, 0), min(cols.max() + m + 1, w))


class MLPPoisson:
    """Perception ``mlp-poisson`` of one sensor."""

    name = "mlp-poisson"

    def __init__(self, model: GradientMLP, config: MLPPoissonConfig, rows: int, cols: int,
                 pixel_size: float) -> None:
        self.model = copy.deepcopy(model).double().eval()  # float64: see base.rounded
        self.config = config
        self.rows, self.cols, self.pixel_size = rows, cols, pixel_size

    def gradients(self, rgb: np.ndarray, no_contact: np.ndarray,
                  box: tuple[int, int, int, int]) -> tuple[np.ndarray, np.ndarray]:
        """Predicted (dh/dcol, dh/drow) over ``box`` of one image (dimensionless)."""
        r0, r1, c0, c1 = box
        feats = pixel_features(rgb, no_contact)[r0:r1, c0:c1]
        with torch.inference_mode():
            g = self.model(torch.from_numpy(feats.reshape(-1, 5)).double()).numpy()
        g = rounded(g.reshape(r1 - r0, c1 - c0, 2)).astype(np.float64)
        return g[..., 0], g[..., 1]

    def __call__(self, rgb: np.ndarray, no_contact: np.ndarray) -> GelGeometry:
        check_images(rgb, no_contact, self.rows, self.cols)
        k = len(rgb)
        height = np.zeros((k, self.rows, self.cols), np.float32)
        normal = np.zeros((k, self.rows, self.cols, 3), np.float32)
        normal[..., 2] = -1.0
        for i in range(k):
            box = deformed_box(rgb[i], no_contact, self.config)
            if box is None:
                continue
            r0, r1, c0, c1 = box
            gx, gy = self.gradients(rgb[i], no_contact, box)
            h = rounded(np.maximum(integrate_gradients(gx, gy), 0))
            height[i, r0:r1, c0:c1] = h * np.float32(self.pixel_size)
            normal[i, r0:r1, c0:c1] = normals_from_gradients(gx, gy)
        top = height.reshape(k, -1).max(axis=1) if k else np.zeros(0)
        cut = np.maximum(self.config.mask_fraction * top, self.config.mask_min)
        mask = height > cut[:, None, None].astype(np.float32)
        return GelGeometry(np.where(mask, height, 0).astype(np.float32), mask, normal)
