"""Lofted solids: closed meshes through a stack of rings, and the rings the extra shapes use.

``loft`` skins K rings of N points each (same point order in every ring) with quads and caps
both ends with a fan from the ring centroid, so every end ring must be star-shaped about its
centroid (convex rings always are). Units are the caller's (centimetres in the generators).
"""

from __future__ import annotations

import numpy as np
import trimesh


def loft(rings: np.ndarray) -> trimesh.Trimesh:
    """Closed, outward-wound solid through ``rings`` (K, N, 3), K >= 2, N >= 3."""
    rings = np.asarray(rings, dtype=np.float64)
    k, n = rings.shape[:2]
    verts = np.vstack([rings.reshape(-1, 3), rings[0].mean(axis=0), rings[-1].mean(axis=0)])
    c0, c1 = k * n, k * n + 1
    ring = np.arange(k - 1)[:, None] * n
    j = np.arange(n)[None, :]
    a, b = ring + j, ring + (j + 1) % n
    c, d = b + n, a + n
    sides = np.concatenate(
        [np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)]
    )
    jj = np.arange(n)
    start = np.column_stack([np.full(n, c0), (jj + 1) % n, jj])
    end = np.column_stack([np.full(n, c1), (k - 1) * n + jj, (k - 1) * n + (jj + 1) % n])
    mesh = trimesh.Trimesh(verts, np.vstack([sides, start, end]), process=False)
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def rounded_rect_ring(
    half_x: float, half_z: float, radius: float, per_corner: int = 12
) -> np.ndarray:
    """(4 * per_corner, 2) counter-clockwise points of a rounded rectangle centred at 0.

    The corner radius is clipped to 0.97 of the smaller half-extent, so a radius equal to it
    gives a stadium (an oval with straight sides).
    """
    radius = float(np.clip(radius, 1e-3 * min(half_x, half_z), 0.97 * min(half_x, half_z)))
    cx, cz = half_x - radius, half_z - radius
    pts = []
    for q, (sx, sz) in enumerate([(1, 1), (-1, 1), (-1, -1), (1, -1)]):
        a = np.linspace(q * np.pi / 2, (q + 1) * np.pi / 2, per_corner)
        pts.append(np.column_stack([sx * cx + radius * np.cos(a), sz * cz + radius * np.sin(a)]))
    return np.vstack(pts)


def airfoil_ring(thickness: float, n: int = 14) -> np.ndarray:
    """(2n - 1, 2) closed symmetric NACA-00xx outline, chord 0 (leading edge) to 1.

    Column 0 runs along the chord, column 1 across it; ``thickness`` is the maximum thickness
    over the chord. The trailing edge keeps a small finite thickness (no duplicate points).
    """
    u = 0.5 * (1.0 - np.cos(np.linspace(0.0, np.pi, n)))
    yt = 5 * thickness * (0.2969 * np.sqrt(u) - 0.126 * u - 0.3516 * u**2 + 0.2843 * u**3)
    yt -= 5 * thickness * 0.1015 * u**4
    upper = np.column_stack([u, yt])[::-1]  # trailing edge -> leading edge
    lower = np.column_stack([u, -yt])[1:]  # leading edge (shared) -> trailing edge
    return np.vstack([upper, lower])
