"""Differentiable marching tetrahedra on analytic SDFs: radius, closedness, gradients."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from reconstruct.geometry import SceneBound, band_tet_grid, face_adjacency, marching_tets
from reconstruct.geometry.marching_tets import TRIANGLE_COUNT


def _sphere_grid(res: int, r: float, band: float = 2.0):
    ax = np.linspace(-1, 1, res + 1)
    x = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), -1)
    grid = band_tet_grid(np.linalg.norm(x, axis=-1) - r, SceneBound(np.zeros(3), 1.0), band)
    pos = torch.as_tensor(grid.vertices)
    return pos, torch.as_tensor(grid.tets), pos.norm(dim=1) - r


def test_table_counts():
    assert TRIANGLE_COUNT[0] == TRIANGLE_COUNT[15] == 0
    assert sorted(TRIANGLE_COUNT.tolist()).count(1) == 8
    assert sorted(TRIANGLE_COUNT.tolist()).count(2) == 6


def test_sphere_radius_closed_and_outward():
    r = 0.6
    pos, tets, sdf = _sphere_grid(32, r)
    surf = marching_tets(pos, sdf, tets)
    radius = surf.verts.norm(dim=1)
    # linear interpolation along a tet edge of length L (up to sqrt(3) cells of 1/16) cuts a
    # sphere within L^2 / (8 r)
    assert float((radius - r).abs().max()) < (np.sqrt(3) / 16) ** 2 / (8 * r)
    mesh = trimesh.Trimesh(surf.verts.numpy(), surf.faces.numpy(), process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.volume == pytest.approx(4 / 3 * np.pi * r**3, rel=1e-2)  # > 0: outward
    assert len(face_adjacency(surf.faces)) == 3 * len(surf.faces) // 2  # closed 2-manifold


def test_empty_when_no_sign_change():
    pos, tets, sdf = _sphere_grid(8, 0.6)
    surf = marching_tets(pos, sdf.abs() + 0.1, tets)
    assert surf.verts.shape == (0, 3) and surf.faces.shape == (0, 3)


def test_gradients_match_finite_differences():
    pos, tets, sdf = _sphere_grid(6, 0.55, band=1.0)
    w = torch.randn(1000, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(0))

    def score(p: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
        v = marching_tets(p, s, tets).verts
        return (v * w[: len(v)]).sum()

    s = sdf.clone().requires_grad_(True)
    p = pos.clone().requires_grad_(True)
    assert torch.autograd.gradcheck(score, (p, s), eps=1e-7, atol=1e-5)
