"""Height from surface gradients: a fast Poisson solver (discrete sine transform, scipy).

Given the gradients ``gx = dh/dcol`` and ``gy = dh/drow`` of a height map (both in height per
pixel, i.e. dimensionless when the height is in pixels), the height that best fits them in the
least-squares sense solves ``laplacian(h) = d(gx)/dcol + d(gy)/drow``. With ``h = 0`` on the
border of the region (the gel is flat outside the deformed area) the 5-point Laplacian is
diagonal in the type-I sine basis, so one forward and one inverse DST solve it exactly in
O(N log N).
"""

from __future__ import annotations

import numpy as np
from scipy.fft import dstn, idstn


def divergence(gx: np.ndarray, gy: np.ndarray) -> np.ndarray:
    """Central-difference divergence of a gradient field (zero outside the array)."""
    div = np.zeros(gx.shape, dtype=np.float64)
    div[:, 1:-1] += (gx[:, 2:] - gx[:, :-2]) / 2.0
    div[1:-1, :] += (gy[2:, :] - gy[:-2, :]) / 2.0
    return div


def integrate_gradients(gx: np.ndarray, gy: np.ndarray) -> np.ndarray:
    """The height map (same shape as the gradients) whose gradients best match ``gx``, ``gy``,
    zero on the border of the array.

    Args:
        gx: (H, W) dh/dcol, height units per pixel.
        gy: (H, W) dh/drow.

    Returns:
        (H, W) float64 height, in the gradients' height units.
    """
    gx, gy = np.asarray(gx, dtype=np.float64), np.asarray(gy, dtype=np.float64)
    if gx.shape != gy.shape or gx.ndim != 2:
        raise ValueError(f"gradients must be two (H, W) maps, got {gx.shape} and {gy.shape}")
    h, w = gx.shape
    out = np.zeros((h, w))
    if h < 3 or w < 3:
        return out
    f = divergence(gx, gy)[1:-1, 1:-1]
    j = np.arange(1, h - 1)[:, None]
    k = np.arange(1, w - 1)[None, :]
    eig = (2.0 * np.cos(np.pi * j / (h - 1)) - 2.0) + (2.0 * np.cos(np.pi * k / (w - 1)) - 2.0)
    out[1:-1, 1:-1] = idstn(dstn(f, type=1) / eig, type=1)
    return out


def normals_from_gradients(gx: np.ndarray, gy: np.ndarray) -> np.ndarray:
    """(H, W, 3) float32 unit outward normals (sensor frame) of the surface ``z = -h``.

    The gradients are of the indentation ``h`` per unit length on the gel (dimensionless); the
    object's outward normal faces the camera: ``(-gx, -gy, -1) / norm``.
    """
    inv = 1.0 / np.sqrt(gx * gx + gy * gy + 1.0)
    return np.stack([-gx * inv, -gy * inv, -inv], axis=-1).astype(np.float32)
