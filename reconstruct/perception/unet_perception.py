"""Perception ``unet``: the U-Net's integer program on a sensor's images, then the mask's
clean-up.

The network (``unet.py``) runs as its integer program (``integer_unet.py``): the same bits on
every CPU and thread count. Heights (softplus) and normals (normalised) are computed in float64
from the program's exact output and rounded to multiples of 2^-16 (``base.rounded``).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from reconstruct.perception.base import (
    OUTPUT_BITS,
    GelGeometry,
    changed_pixels,
    check_images,
    rounded,
)
from reconstruct.perception.integer_unet import IntegerUNet, input_integers, run_program
from reconstruct.perception.kernels import unit_normals

# The mask's clean-up (chosen on the training objects held out, see docs/perception.md):
# a contact component must show colour change (at least EVIDENCE of its pixels changed by more
# than CHANGE grey levels, channel sum after a 5x5 box filter), else it is a guess (a flat
# contact looks like the background); of the rest, components smaller than MIN_COMPONENT of
# the largest are dropped; holes are filled.
EVIDENCE = 0.01
CHANGE = 15.0
MIN_COMPONENT = 0.25


class UNetPerception:
    """Perception ``unet`` of one sensor: the integer program run on batches of images."""

    name = "unet"

    def __init__(self, program: IntegerUNet, mask_logit: float = 0.0, batch: int = 1) -> None:
        self.program, self.batch = program, batch
        self.rows, self.cols = program.rows, program.cols
        self.mask_logit = mask_logit  # contact where the mask head's logit exceeds this

    def raw(self, rgb: np.ndarray, no_contact: np.ndarray) -> np.ndarray:
        """(K, 5, H, W) float64 head output: height before softplus (mm), normal before
        normalising, mask logit."""
        check_images(rgb, no_contact, self.rows, self.cols)
        pool = self.program.config.pool
        outs = [run_program(self.program, input_integers(rgb[i:i + self.batch], no_contact,
                                                         pool))
                for i in range(0, len(rgb), self.batch)]
        return np.concatenate(outs) if outs else np.zeros((0, 5, self.rows, self.cols))

    def __call__(self, rgb: np.ndarray, no_contact: np.ndarray) -> GelGeometry:
        out = self.raw(rgb, no_contact)
        mask = np.zeros((len(out), self.rows, self.cols), bool)
        for i, raw in enumerate(out[:, 4] > self.mask_logit):
            mask[i] = clean_mask(raw, changed_pixels(rgb[i], no_contact, CHANGE))
        height = np.zeros(mask.shape, np.float32)
        height[mask] = rounded(np.logaddexp(0.0, out[:, 0][mask])) * np.float32(1e-3)
        return GelGeometry(height, mask, unit_normals(out[:, 1:4], OUTPUT_BITS))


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
    return filled(np.isin(labels, index[sizes >= min_component * sizes.max()]))


def filled(mask: np.ndarray) -> np.ndarray:
    """``mask`` with its holes filled (as ``ndimage.binary_fill_holes``): the background's
    4-connected components that do not reach the image border."""
    labels, n = ndimage.label(~mask)
    if n == 0:
        return mask
    border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    return ~np.isin(labels, border[border > 0])
