"""Invariants every procedural shape must satisfy (shared by the shape test files)."""

from __future__ import annotations

import numpy as np
import trimesh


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
