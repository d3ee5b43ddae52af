"""Compiled builders of the sensor's ray grids and of the per-ray hit classification.

A touch casts two grids of one ray per pixel: the orthographic pressing grid (origins on a
plane behind the gel, all along the sensor's +z) and the virtual camera's perspective grid.
Building 76,800 rays with numpy broadcasting over a trailing axis of 3 costs more than the cast
itself, so these loops are compiled. Every value is computed with separate multiplies and adds
in a fixed order (numba does not fuse them into FMAs), so a ray has the same bits on every CPU.
Rays are written as Open3D's (N, 6) float32 layout: origin, direction.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def ortho_grid(xs, ys, z0, rotation, origin, box, out):  # pragma: no cover - compiled
    """Rays of every ``step``-th pixel of ``box`` = (r0, r1, c0, c1, step), row-major:
    origin + R (x_c, y_r, z0), direction R e_z.

    ``xs`` (W,) and ``ys`` (H,) are pixel-centre coordinates in the sensor frame (metres),
    ``rotation`` (3, 3) and ``origin`` (3,) float64; ``out`` (n, 6) float32.
    """
    n = 0
    for r in range(box[0], box[1], box[4]):
        y = ys[r]
        for c in range(box[2], box[3], box[4]):
            x = xs[c]
            for k in range(3):
                out[n, k] = origin[k] + ((rotation[k, 0] * x + rotation[k, 1] * y)
                                         + rotation[k, 2] * z0)
                out[n, 3 + k] = rotation[k, 2]
            n += 1


@njit(cache=True, nogil=True)
def camera_grid(xs, ys, focal, rotation, origin, box, out):  # pragma: no cover - compiled
    """Perspective rays from ``origin`` through the pixel centres: direction R (x/f, y/f, 1)."""
    n = 0
    for r in range(box[0], box[1]):
        y = ys[r] / focal
        for c in range(box[2], box[3]):
            x = xs[c] / focal
            for k in range(3):
                out[n, k] = origin[k]
                out[n, 3 + k] = (rotation[k, 0] * x + rotation[k, 1] * y) + rotation[k, 2]
            n += 1


@njit(cache=True, nogil=True)
def classify_hits(t, normal, rays, closed, surface, inside):  # pragma: no cover - compiled
    """Turn hit normals towards the ray origin in place; fill ``surface`` and ``inside``.

    A hit whose face normal points along the ray is a back face: for a ``closed`` mesh the ray
    started inside the object (``inside``, not ``surface``); for an open mesh it is surface.
    Misses (t = inf) have zero normals and are neither.
    """
    for i in range(t.shape[0]):
        d = (normal[i, 0] * rays[i, 3] + normal[i, 1] * rays[i, 4]) + normal[i, 2] * rays[i, 5]
        back = d > 0
        if back:
            normal[i, 0], normal[i, 1], normal[i, 2] = -normal[i, 0], -normal[i, 1], -normal[i, 2]
        hit = t[i] < np.inf
        inside[i] = closed and back
        surface[i] = hit and not (closed and back)
