"""Compiled forward and backward of the hash encoding's lookup (float32 points, no x-gradient).

Bit for bit the arithmetic of :class:`reconstruct.geometry.hash_grid.HashEncoding`'s torch
path, in one pass over the points instead of ~20 tensor ops per level:

- corner rows and trilinear weights as ``_level_index_weight`` makes them (``pos = x * R``,
  ``base = clamp(floor(pos), 0, R - 1)``, ``frac = pos - base``, weight ``(wx * wy) * wz`` for
  corner ``k = 4 bx + 2 by + bz``);
- features as ``embedding_bag(mode="sum", per_sample_weights)`` sums them: a fused
  multiply-add per corner in corner order, starting from zero;
- the table gradient as ``index_add_`` scatters ``grad * w`` in (point, level, corner) order;
- for points that need an x-gradient (the torch path), :func:`lookup_backward` gives that
  path's table and weight gradients in one pass.

The same operations in the same order give the same bits on every CPU (``llvm.fma`` is
correctly rounded wherever it runs). Rows and weights are recomputed in the backward pass
rather than stored.
"""

from __future__ import annotations

import numpy as np
from numba import njit, types
from numba.extending import intrinsic

PRIME_Y, PRIME_Z = 2654435761, 805459861


@intrinsic
def _fma(typingctx, a, b, c):  # pragma: no cover - compiled
    """a * b + c rounded once (float32)."""
    sig = types.float32(types.float32, types.float32, types.float32)

    def codegen(context, builder, signature, args):
        return builder.fma(*args)

    return sig, codegen


@njit(cache=True, nogil=True, inline="always")
def _axis(u, r):  # pragma: no cover - compiled
    """Lower cell index and the (lower, upper) corner weights of coordinate u at R = r."""
    pos = u * np.float32(r)
    base = min(max(np.floor(pos), np.float32(0.0)), np.float32(r - 1))
    frac = pos - base
    return np.int64(base), np.float32(1.0) - frac, frac


@njit(cache=True, nogil=True)
def _level_corners(x, r, is_dense, mask, offset, rows, weights):  # pragma: no cover
    """rows (N, 8) int64 and weights (N, 8) float32 of points x (N, 3) at one level
    (resolution r, dense or hashed with ``mask``, first row ``offset``). Computed for all the
    points before any table row is read, so the gathers that follow do not wait on them."""
    s = r + 1
    for n in range(x.shape[0]):
        ix, x0, x1 = _axis(x[n, 0], r)
        iy, y0, y1 = _axis(x[n, 1], r)
        iz, z0, z1 = _axis(x[n, 2], r)
        for k in range(8):
            bx, by, bz = k >> 2, (k >> 1) & 1, k & 1
            cx, cy, cz = ix + bx, iy + by, iz + bz
            if is_dense:
                row = cx + s * cy + (s * s) * cz
            else:
                row = (cx ^ (cy * PRIME_Y) ^ (cz * PRIME_Z)) & mask
            rows[n, k] = row + offset
            weights[n, k] = ((x1 if bx else x0) * (y1 if by else y0)) * (z1 if bz else z0)


@njit(cache=True, nogil=True)
def encode(x, res, dense, mask, offsets, active, table, out):  # pragma: no cover - compiled
    """out[n, l * F + f] = sum_k w_k table[row_k, f] for the first ``active`` levels.

    x (N, 3) float32 in [0, 1]; res, dense, mask, offsets per level; table (rows, F) float32;
    out (N, levels * F) float32, written only in the active levels' columns.
    """
    feats = table.shape[1]
    rows = np.empty((x.shape[0], 8), np.int64)
    weights = np.empty((x.shape[0], 8), np.float32)
    for lvl in range(active):  # level by level: one level's rows stay in cache
        _level_corners(x, res[lvl], dense[lvl], mask[lvl], offsets[lvl], rows, weights)
        for n in range(x.shape[0]):
            for f in range(feats):
                acc = np.float32(0.0)
                for k in range(8):
                    acc = _fma(weights[n, k], table[rows[n, k], f], acc)
                out[n, lvl * feats + f] = acc


@njit(cache=True, nogil=True)
def scatter_grad(x, res, dense, mask, offsets, active, grad, g_table):  # pragma: no cover
    """g_table[row_k, f] += grad[n, l * F + f] * w_k over points, levels, corners in order."""
    feats = g_table.shape[1]
    rows = np.empty((x.shape[0], 8), np.int64)
    weights = np.empty((x.shape[0], 8), np.float32)
    for lvl in range(active):  # the levels' rows are disjoint: each row sees (n, k) order
        _level_corners(x, res[lvl], dense[lvl], mask[lvl], offsets[lvl], rows, weights)
        for n in range(x.shape[0]):
            for k in range(8):
                for f in range(feats):
                    g_table[rows[n, k], f] += grad[n, lvl * feats + f] * weights[n, k]


@njit(cache=True, nogil=True)
def lookup_backward(table, idx, w, grad, g_table, g_w):  # pragma: no cover - compiled
    """The backward of the torch path's weighted row sums ``out[m] = sum_k w[m, k]
    table[idx[m, k]]``: ``g_table[idx[m, k], f] += grad[m, f] * w[m, k]`` in (m, k) order
    (``index_add_``'s) and ``g_w[m, k] = sum_f table[idx[m, k], f] * grad[m, f]`` summed from
    zero in f order (torch's ``sum`` of two features). idx (M, 8) int64, w (M, 8) and grad
    (M, F) float32; g_table zeroed (rows, F), g_w (M, 8)."""
    feats = table.shape[1]
    for m in range(idx.shape[0]):
        for k in range(8):
            row = idx[m, k]
            acc = np.float32(0.0)
            for f in range(feats):
                g_table[row, f] += grad[m, f] * w[m, k]
                acc += table[row, f] * grad[m, f]
            g_w[m, k] = acc
