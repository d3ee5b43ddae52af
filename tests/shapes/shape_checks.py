"""Shared by the shape test files: cached shapes, plane sections, rays and the invariants every
procedural shape must satisfy."""

from __future__ import annotations

from functools import cache

import numpy as np
import trimesh

from tactbench.shapes import make_shape


def assert_normalised_solid(m: trimesh.Trimesh, max_faces: int) -> None:
    """Watertight, consistently wound, positive volume, one body, bbox centre 0 and diagonal 1,
    1000..max_faces non-degenerate faces, finite vertices."""
    assert m.is_watertight
    assert m.is_winding_consistent
    assert m.volume > 0
    assert len(m.split(only_watertight=False)) == 1
    lo, hi = m.bounds
    np.testing.assert_allclose((lo + hi) / 2, 0.0, atol=1e-6)
    assert abs(np.linalg.norm(hi - lo) - 1.0) < 1e-6
    assert 1000 <= len(m.faces) <= max_faces
    assert m.area_faces.min() > 1e-12
    assert m.nondegenerate_faces().all()
    assert np.isfinite(m.vertices).all()


@cache
def shape(category: str, seed: int) -> trimesh.Trimesh:
    return make_shape(category, seed)


def section(mesh: trimesh.Trimesh, axis: int, level: float):
    normal = np.zeros(3)
    normal[axis] = 1.0
    origin = np.zeros(3)
    origin[axis] = level
    return mesh.section(plane_origin=origin, plane_normal=normal)


def section_width(mesh: trimesh.Trimesh, axis: int, level: float, along: int = 0) -> float:
    """Extent along axis ``along`` of the plane section ``x[axis] = level`` (0 if empty)."""
    sec = section(mesh, axis, level)
    if sec is None:
        return 0.0
    v = np.asarray(sec.vertices)[:, along]
    return float(v.max() - v.min())


def first_hit_down(mesh: trimesh.Trimesh, x: float, z: float) -> float:
    """y of the first surface hit by a ray cast along -y from above the mesh at (x, z)."""
    top = mesh.bounds[1, 1]
    locs, _, _ = mesh.ray.intersects_location([[x, top + 0.1, z]], [[0.0, -1.0, 0.0]])
    assert len(locs) > 0
    return float(locs[:, 1].max())
