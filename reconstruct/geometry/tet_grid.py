"""Tetrahedral grids made in code: a cube grid over the scene bound, each cube split into six
tetrahedra (the Kuhn / Freudenthal split: every cube is cut the same way, so neighbouring cubes
share their faces' diagonals and the tetrahedra form one conforming mesh).

``band_tet_grid(values, bound, band)`` keeps only the cubes within ``band`` cells of the zero
level of SDF samples on the grid's vertices, the narrow band that DMTet refines.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import permutations

import numpy as np

from reconstruct.geometry.bound import SceneBound
from tactbench.errors import TactbenchError

_CORNERS = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)])


def _kuhn_tets() -> np.ndarray:
    """(6, 4) corner indices (into ``_CORNERS``) of the six tetrahedra of a unit cube: the
    monotone paths from corner (0,0,0) to (1,1,1), one per order of the axes, each ordered
    so that its signed volume is positive."""
    out = []
    for order in permutations(range(3)):
        c = np.zeros(3, dtype=int)
        path = [c.copy()]
        for axis in order:
            c[axis] = 1
            path.append(c.copy())
        tet = [int(p[0] * 4 + p[1] * 2 + p[2]) for p in path]
        a, b, c, d = (_CORNERS[i] for i in tet)
        if np.linalg.det(np.stack([b - a, c - a, d - a])) < 0:  # odd order: swap to orient
            tet[2], tet[3] = tet[3], tet[2]
        out.append(tet)
    return np.array(out, dtype=np.int64)


KUHN_TETS = _kuhn_tets()


@dataclass(frozen=True, eq=False)
class TetGrid:
    """A tetrahedral grid in world metres.

    vertices (V, 3) float64 rest positions; tets (T, 4) int64 vertex indices, positively
    oriented; cell: the cube edge length (metres); grid_index (V,) int64 index of each vertex in
    the full (R+1)^3 vertex grid (row-major i, j, k).
    """

    vertices: np.ndarray
    tets: np.ndarray
    cell: float
    grid_index: np.ndarray


def cube_tets(cells: np.ndarray, res: int) -> np.ndarray:
    """(6 C, 4) vertex indices in the (res+1)^3 vertex grid of the tetrahedra of the cubes whose
    lowest corners are ``cells`` (C, 3) integer grid coordinates."""
    n = res + 1
    corner = cells[:, None, :] + _CORNERS[None]  # (C, 8, 3)
    flat = (corner[..., 0] * n + corner[..., 1]) * n + corner[..., 2]  # (C, 8)
    return flat[:, KUHN_TETS].reshape(-1, 4)


def band_tet_grid(values: np.ndarray, bound: SceneBound, band: float) -> TetGrid:
    """The cubes of the grid over ``bound``'s cube whose corners come within ``band`` cells of
    the zero level of ``values``, as tetrahedra.

    values: (R+1, R+1, R+1) SDF samples (metres) on the grid vertices, vertex (i, j, k) at
    ``centre - radius + (i, j, k) * cell`` with ``cell = 2 radius / R`` (the layout of
    :func:`reconstruct.geometry.sample_grid`); band >= 0.5: half-width in cells.
    """
    if values.ndim != 3 or len(set(values.shape)) != 1 or values.shape[0] < 3:
        raise TactbenchError(f"a tet grid needs an (R+1)^3 cube of SDF samples, got "
                             f"{values.shape}")
    if band < 0.5:
        raise TactbenchError(f"the tet-grid band must be >= 0.5 cells, got {band}")
    res = values.shape[0] - 1
    cell = 2.0 * float(bound.radius) / res
    v = values.astype(np.float64)
    corners = np.stack([v[i:res + i, j:res + j, k:res + k] for i, j, k in _CORNERS], -1)
    near = (np.abs(corners).min(-1) < band * cell) | (corners.min(-1) < 0) & (corners.max(-1) > 0)
    cells = np.argwhere(near)
    if len(cells) == 0:
        raise TactbenchError("the SDF has no surface inside the bound: no tetrahedra to refine")
    tets_full = cube_tets(cells, res)
    used, tets = np.unique(tets_full, return_inverse=True)
    ijk = np.stack(np.unravel_index(used, (res + 1,) * 3), -1)
    lo = np.asarray(bound.centre, dtype=np.float64) - float(bound.radius)
    return TetGrid(lo + ijk * cell, tets.reshape(-1, 4).astype(np.int64), cell, used)
