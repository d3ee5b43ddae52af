"""The cube grid split into tetrahedra: orientation, volume, conformity, the narrow band."""

from __future__ import annotations

import numpy as np
import pytest

from reconstruct.geometry import SceneBound, band_tet_grid
from reconstruct.geometry.tet_grid import KUHN_TETS, cube_tets
from tactbench.errors import TactbenchError


def _volumes(v: np.ndarray, t: np.ndarray) -> np.ndarray:
    e = np.stack([v[t[:, i]] - v[t[:, 0]] for i in (1, 2, 3)], 1)
    return np.linalg.det(e) / 6


def _sphere_values(res: int, r: float) -> np.ndarray:
    ax = np.linspace(-1, 1, res + 1)
    x = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), -1)
    return np.linalg.norm(x, axis=-1) - r


def test_kuhn_split_fills_the_cube_with_positive_tets():
    corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], float)
    vol = _volumes(corners, KUHN_TETS)
    assert np.all(vol > 0) and vol.sum() == pytest.approx(1.0)


def test_full_grid_is_conforming():
    """Every interior triangle is shared by exactly two tets, every boundary one by one."""
    res = 3
    cells = np.argwhere(np.ones((res, res, res), bool))
    tets = cube_tets(cells, res)
    faces = np.sort(np.concatenate([tets[:, [a, b, c]] for a, b, c in
                                    ((0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3))]), axis=1)
    _, count = np.unique(faces, axis=0, return_counts=True)
    assert set(count) == {1, 2}
    assert (count == 1).sum() == 6 * res * res * 2  # two triangles per boundary square


def test_band_keeps_the_cubes_near_the_surface():
    bound = SceneBound(np.zeros(3), 1.0)
    res, r = 32, 0.6
    grid = band_tet_grid(_sphere_values(res, r), bound, band=2.0)
    assert grid.cell == pytest.approx(2 / res)
    assert np.all(_volumes(grid.vertices, grid.tets) > 0)
    dist = np.abs(np.linalg.norm(grid.vertices, axis=1) - r)
    assert dist.max() < (2.0 + np.sqrt(3)) * grid.cell  # nothing far from the surface
    wide = band_tet_grid(_sphere_values(res, r), bound, band=4.0)
    assert len(wide.tets) > len(grid.tets)


def test_band_errors():
    bound = SceneBound(np.zeros(3), 1.0)
    with pytest.raises(TactbenchError, match="no surface"):
        band_tet_grid(np.ones((9, 9, 9)), bound, 1.0)
    with pytest.raises(TactbenchError, match="band"):
        band_tet_grid(_sphere_values(8, 0.5), bound, 0.1)
    with pytest.raises(TactbenchError, match=r"\(R\+1\)\^3"):
        band_tet_grid(np.ones((9, 9, 8)), bound, 1.0)
