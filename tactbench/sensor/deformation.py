"""Gel deformation approximation (Taxim's pyramid of Gaussian blurs).

The rigid object's indentation map is blurred repeatedly with shrinking Gaussian kernels; after
each blur the object heights are re-imposed where the object is in firm contact (indentation
above ``contact_scale`` x press depth), so the gel keeps the object's shape there and falls off
smoothly around it. A last small blur smooths the seam.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np
from numba import njit

from tactbench.errors import TactbenchError


@dataclass(frozen=True)
class DeformationConfig:
    """Settings of :func:`deform_gel`.

    Attributes:
        contact_scale: firm-contact threshold as a fraction of the press depth (Taxim: 0.4).
        kernel_sizes: blur kernel sizes in pixels at ``reference_width`` (Taxim's 640 px).
        final_kernel: size of the last smoothing blur at ``reference_width`` (Taxim: 5).
        reference_width: image width the kernel sizes are given for, pixels.
        scale_with_width: scale kernels by image width / reference_width (kept odd, >= 3).
    """

    contact_scale: float = 0.4
    kernel_sizes: tuple[int, ...] = (201, 101, 51, 21, 11, 5)
    final_kernel: int = 5
    reference_width: int = 640
    scale_with_width: bool = True


def scaled_kernel(size: int, width: int, config: DeformationConfig) -> int:
    """Kernel size for an image ``width`` pixels wide: scaled, rounded, odd, at least 3."""
    k = size * width / config.reference_width if config.scale_with_width else float(size)
    k = int(np.floor(k + 0.5))
    return max(3, k if k % 2 == 1 else k + 1)


def deform_gel(height: np.ndarray, press_depth: float, config: DeformationConfig) -> np.ndarray:
    """Gel surface indentation after pressing an object ``press_depth`` deep.

    Args:
        height: (H, W) object indentation into the undeformed gel, metres (>= 0; 0 = no contact).
        press_depth: how far the sensor was pressed past first contact, metres (> 0).
        config: blur pyramid settings.

    Returns:
        (H, W) float32 gel indentation in metres: equal to ``height`` where it exceeds
        ``contact_scale * press_depth`` (up to the final blur), smooth and >= 0 elsewhere, never
        above ``height.max()``.
    """
    h = np.asarray(height, dtype=np.float32)
    if h.ndim != 2:
        raise TactbenchError(f"height map has shape {h.shape}; give one (H, W) map per touch")
    if not np.isfinite(h).all():
        raise TactbenchError("height map holds NaN or infinite values; fix the contact stage")
    if not press_depth > 0:
        raise TactbenchError(f"press depth {press_depth} m must be positive")
    h = np.maximum(h, 0.0)
    out = np.zeros_like(h)
    width = h.shape[1]
    kernels = [scaled_kernel(k, width, config) for k in config.kernel_sizes]
    final = scaled_kernel(config.final_kernel, width, config)
    # Work on the bounding box of the contact plus the total blur reach: identical result.
    reach = sum(k // 2 for k in kernels) + final // 2
    box = nonzero_box(h, reach)
    if box is None:
        return out
    r0, r1, c0, c1 = box
    obj = h[r0:r1, c0:c1]
    mask = obj > np.float32(config.contact_scale * press_depth)
    fixed = obj[mask]
    z = obj.copy()
    for k in kernels:
        z = cv2.GaussianBlur(z, (k, k), 0)
        z[mask] = fixed
    z = cv2.GaussianBlur(z, (final, final), 0)
    out[r0:r1, c0:c1] = np.clip(z, 0.0, float(h.max()))
    return out


KERNEL_SCALE_KEY = "deformation_kernel_scale"  # calibration meta: kernels fitted to real presses


def scale_kernels(config: DeformationConfig, scale: float) -> DeformationConfig:
    """``config`` with every kernel size (pyramid and final) times ``scale``, kept odd."""
    if not (np.isfinite(scale) and 0 < scale <= 4):
        raise TactbenchError(f"deformation kernel scale {scale} must be in (0, 4]")

    def odd(k: int) -> int:
        k = int(np.floor(k * scale + 0.5))
        return max(3, k if k % 2 == 1 else k + 1)

    return replace(config, kernel_sizes=tuple(odd(k) for k in config.kernel_sizes),
                   final_kernel=odd(config.final_kernel))


def calibrated_deformation(config: DeformationConfig, meta: dict) -> DeformationConfig:
    """The deformation a calibration was fitted with: a table fitted to real presses records
    the kernel scale that reproduced them (``KERNEL_SCALE_KEY`` in its meta); others keep
    ``config``."""
    scale = meta.get(KERNEL_SCALE_KEY)
    return config if scale is None else scale_kernels(config, float(scale))


def nonzero_box(h: np.ndarray, margin: int) -> tuple[int, int, int, int] | None:
    """(r0, r1, c0, c1) of the non-zero pixels of ``h`` grown by ``margin``; None if all zero."""
    r0, r1, c0, c1 = _nonzero_extent(np.ascontiguousarray(h))
    if r1 < 0:
        return None
    rows, cols = h.shape
    return (max(r0 - margin, 0), min(r1 + margin + 1, rows), max(c0 - margin, 0),
            min(c1 + margin + 1, cols))


@njit(cache=True, nogil=True)
def _nonzero_extent(h):  # pragma: no cover - compiled
    """First and last row and column of ``h`` (H, W) holding a non-zero; rows -1 if none.
    One branch-free pass (the loops run on SIMD lanes), then two short scans."""
    rows, cols = h.shape
    in_col = np.zeros(cols, np.uint8)
    r0, r1 = rows, -1
    for r in range(rows):
        row, in_row = h[r], np.uint8(0)
        for c in range(cols):
            nonzero = np.uint8(row[c] != 0)
            in_col[c] |= nonzero
            in_row |= nonzero
        if in_row:
            r0, r1 = min(r0, r), r
    c0, c1 = 0, cols - 1
    if r1 >= 0:
        while not in_col[c0]:
            c0 += 1
        while not in_col[c1]:
            c1 -= 1
    return r0, r1, c0, c1
