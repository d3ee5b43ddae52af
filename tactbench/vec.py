"""Small vector algebra with the same bits on every x86-64 CPU.

numpy's ``@``, ``dot`` and 1-D ``linalg.norm`` call BLAS, whose kernels are chosen per CPU
(AVX-512, AVX2, SSE) and sum in different orders, so the last bits of a rotated ray or a
weighted centroid differ between two machines, and a threshold or an ``argmax`` downstream can
flip. These helpers use only elementwise multiply / add / sqrt and numpy's pairwise ``sum``,
which are exactly rounded IEEE operations in a fixed order on every CPU
(``benchmarks/determinism.py`` checks it under emulated CPUs).
"""

from __future__ import annotations

import numpy as np


def rotate(points: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """``points @ rotation.T`` for (N, 3) or (3,) points and a (3, 3) matrix, BLAS-free.

    The result has the dtype of ``points`` (the matrix is cast to it).
    """
    p = np.asarray(points)
    r = np.asarray(rotation, dtype=p.dtype)
    return p[..., 0, None] * r[:, 0] + p[..., 1, None] * r[:, 1] + p[..., 2, None] * r[:, 2]


def rotate_inverse(points: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """``points @ rotation`` (world -> local for an orthonormal ``rotation``), BLAS-free."""
    return rotate(points, np.asarray(rotation).T)


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot product of (..., 3) arrays (broadcasting), BLAS-free."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def norm(v: np.ndarray) -> np.ndarray:
    """Euclidean length of (..., 3) vectors, BLAS-free."""
    return np.sqrt(dot(v, v))


def weighted_sum(values: np.ndarray, weights: np.ndarray) -> float:
    """``values @ weights`` for 1-D arrays by numpy's pairwise sum (BLAS-free)."""
    return float(np.sum(np.multiply(values, weights, dtype=np.float64)))


def quantize(x: np.ndarray, step: float) -> np.ndarray:
    """``x`` rounded to the nearest multiple of ``step`` (a power of two keeps it exact).

    Applied to values computed with CPU-dependent last bits (transcendental functions, BLAS),
    it makes them identical unless a value lies within those bits of a rounding boundary
    (probability about 1e-16 / step per value).
    """
    return np.round(np.asarray(x, dtype=np.float64) / step) * step
