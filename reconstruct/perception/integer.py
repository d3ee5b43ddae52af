"""Integer arithmetic of the learned perceptions: the same bits on every CPU, at float32 speed.

Activations are integers in 0..LEVELS (one scale per channel) and weights integers (one scale
per output channel) chosen so that, for every input a layer can see, the sum of its absolute
terms stays within EXACT = 2^24: float32 holds every partial sum of a convolution or matrix
product exactly, so the result is the same whatever order the library adds in (SIMD width,
thread count, blocking). Requantising is a per-element multiply, add, round and clamp, each a
correctly rounded IEEE operation.
"""

from __future__ import annotations

import numpy as np
import torch

from reconstruct.perception.kernels import bilinear_taps

EXACT = 2.0 ** 24  # float32 integers are exact up to here
LEVELS = 255.0  # activations are integers 0..LEVELS
PERCENTILE = 99.99  # of a channel's calibration activations, mapped to LEVELS


def integer_weights(w: np.ndarray, bound: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Integer weights (float64) and (C_out,) scales of the real weights ``w`` (C_out, C_in,
    ...) per input integer, whose input integers are at most ``bound`` (C_in,) in magnitude:
    sum(|integer weight| x bound) <= EXACT for every output channel."""
    b = bound.reshape(1, -1, *([1] * (w.ndim - 2)))
    reach = (np.abs(w) * b).reshape(len(w), -1).sum(1)
    taps = int(np.prod(w.shape[2:], dtype=np.int64))
    scale = np.maximum(reach / (EXACT - 0.5 * taps * bound.sum()), 1e-30)
    q = np.round(w / scale.reshape(-1, *([1] * (w.ndim - 1))))
    assert ((np.abs(q) * b).reshape(len(w), -1).sum(1) <= EXACT).all()
    return q, scale


def activation_units(values: np.ndarray) -> np.ndarray:
    """(C,) real value of one activation integer from (C, N) calibration activations."""
    return np.maximum(np.percentile(values, PERCENTILE, axis=1), 1e-8) / LEVELS


def requantised(acc: torch.Tensor, scale: torch.Tensor, offset: torch.Tensor) -> torch.Tensor:
    """``clamp(round(acc * scale + offset), 0, LEVELS)``, in place: the next layer's integers
    (ReLU included) from a layer's exact integer sums."""
    return acc.mul_(scale).add_(offset).round_().clamp_(0.0, LEVELS)


def upsampled(x: np.ndarray, f: int, axis: int) -> np.ndarray:
    """Bilinear upsampling by the integer ``f`` along ``axis`` (align_corners=False, as torch's
    ``interpolate``) times 2f: integer weights, so integers stay exact (int64) and floats take
    one correctly rounded multiply and add per output."""
    lo, hi, w1 = bilinear_taps(x.shape[axis], f)
    shape = [1] * x.ndim
    shape[axis] = len(lo)
    return (np.take(x, lo, axis) * (2 * f - w1).reshape(shape)
            + np.take(x, hi, axis) * w1.reshape(shape))
