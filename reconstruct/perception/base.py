"""What a perception returns, and what every perception checks of its input.

A perception turns tactile images into geometry on the gel grid (see ``camera.py``): the
object's indentation, unit normals and the contact mask per image pixel. It reads only the
images and the sensor's no-contact frame, never a dataset's depth, normal, height or gel arrays.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from reconstruct.perception.kernels import box_change
from tactbench.errors import TactbenchError


@dataclass(frozen=True, eq=False)
class GelGeometry:
    """Perceived geometry of K touches on the gel grid.

    Attributes:
        height: (K, H, W) float32 indentation of the object into the gel, metres (>= 0).
        mask: (K, H, W) bool contact pixels.
        normal: (K, H, W, 3) float32 unit outward normals in the sensor frame (z < 0).
    """

    height: np.ndarray
    mask: np.ndarray
    normal: np.ndarray


class Perception(Protocol):
    """Images -> gel-grid geometry for one sensor (``pixel_size`` metres per pixel)."""

    name: str

    def __call__(self, rgb: np.ndarray, no_contact: np.ndarray) -> GelGeometry: ...


def check_images(rgb: np.ndarray, no_contact: np.ndarray | None, rows: int, cols: int) -> None:
    """Raise a one-line TactbenchError unless the images fit the sensor and a frame is given."""
    if no_contact is None:
        raise TactbenchError(
            "learned perception needs the sensor's no-contact frame, which this dataset lacks "
            "(schema v1); regenerate it with `tactbench generate` or use --perception oracle"
        )
    rgb = np.asarray(rgb)
    if rgb.dtype != np.uint8 or rgb.ndim != 4 or rgb.shape[1:] != (rows, cols, 3):
        raise TactbenchError(f"tactile images must be (K, {rows}, {cols}, 3) uint8, got "
                             f"{rgb.shape} {rgb.dtype}; the perception was made for another "
                             "sensor")
    if np.asarray(no_contact).shape != (rows, cols, 3):
        raise TactbenchError(f"the no-contact frame is {np.asarray(no_contact).shape}, the "
                             f"sensor's images are ({rows}, {cols}, 3)")


def changed_pixels(rgb: np.ndarray, no_contact: np.ndarray, change: float) -> np.ndarray:
    """(H, W) bool: pixels whose colour differs from the no-contact frame by more than
    ``change`` grey levels (summed over the channels, mean of a 5x5 box, edges mirrored).

    Integer sums, so the comparison is exact on every CPU."""
    return box_change(np.ascontiguousarray(rgb, np.uint8),
                      np.ascontiguousarray(no_contact, np.uint8)) > change * 25


# Learned perception runs integer programs (integer.py, exact sums) and computes only its last
# steps (softplus, normalising, the Poisson solve) in float64, whose results it rounds to
# multiples of 2^-OUTPUT_BITS (of mm for heights, of one for normals and gradients): libm and
# FFT results may differ by ~1e-15 between machines, which the rounding hides (a value flips
# only within that of a rounding boundary), so every machine perceives the same arrays
# (docs/reproducibility.md).
OUTPUT_BITS = 16


def rounded(x: np.ndarray, bits: int = OUTPUT_BITS) -> np.ndarray:
    """float64 values rounded to multiples of 2^-bits, as float32."""
    scale = 2.0 ** bits
    return (np.round(np.asarray(x, dtype=np.float64) * scale) / scale).astype(np.float32)
