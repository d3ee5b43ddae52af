"""normalize_mesh and validate_mesh."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from tactbench.errors import TactbenchError
from tactbench.shapes import normalize_mesh, validate_mesh
from tactbench.shapes.normalize import VERTEX_STEP


def test_normalize_round_trip():
    rng = np.random.default_rng(0)
    mesh = trimesh.creation.icosphere(subdivisions=2)
    mesh.apply_scale([3.0, 1.0, 0.5])
    mesh.apply_translation([10.0, -4.0, 2.5])
    before = mesh.vertices.copy()
    out, centre, diag = normalize_mesh(mesh)
    np.testing.assert_array_equal(mesh.vertices, before)  # input untouched
    lo, hi = out.bounds
    np.testing.assert_allclose((lo + hi) / 2, 0.0, atol=VERTEX_STEP)
    assert abs(np.linalg.norm(hi - lo) - 1.0) < 2 * VERTEX_STEP
    np.testing.assert_allclose(centre, [10.0, -4.0, 2.5], atol=1e-9)
    assert abs(diag - np.linalg.norm(mesh.extents)) < 1e-12
    np.testing.assert_allclose(out.vertices * diag + centre, before, atol=VERTEX_STEP * diag)
    assert np.array_equal(np.round(out.vertices / VERTEX_STEP) * VERTEX_STEP, out.vertices)
    pts = rng.normal(size=(5, 3))
    np.testing.assert_allclose(((pts - centre) / diag) * diag + centre, pts)


def test_normalize_hides_last_bit_differences():
    """Two CPUs' last-bit differences in a mesh give the same normalised vertices."""
    mesh = trimesh.creation.icosphere(subdivisions=3)
    other = mesh.copy()
    other.vertices = np.nextafter(other.vertices, np.inf)  # one ulp up, as another CPU may give
    a, _, _ = normalize_mesh(mesh)
    b, _, _ = normalize_mesh(other)
    assert not np.array_equal(mesh.vertices, other.vertices)
    np.testing.assert_array_equal(a.vertices, b.vertices)


def test_normalize_rejects_zero_size():
    mesh = trimesh.Trimesh(vertices=np.ones((3, 3)), faces=[[0, 1, 2]], process=False)
    with pytest.raises(TactbenchError, match="zero size"):
        normalize_mesh(mesh)


def test_validate_clean_mesh_has_no_warnings():
    mesh = trimesh.creation.box()
    assert validate_mesh(mesh, "box") == []


def test_validate_repairs_light_problems():
    box = trimesh.creation.box()
    # split vertices, an inverted winding, a duplicate face and a degenerate face
    tri = box.vertices[box.faces].reshape(-1, 3)
    faces = np.arange(len(tri)).reshape(-1, 3)[:, ::-1]
    faces = np.vstack([faces, faces[:1], [[0, 0, 1]]])
    mesh = trimesh.Trimesh(vertices=tri, faces=faces, process=False)
    warnings = validate_mesh(mesh, "messy.obj")
    assert len(mesh.faces) == 12
    assert len(mesh.vertices) == 8
    assert mesh.is_watertight and mesh.volume > 0
    assert abs(mesh.volume - 1.0) < 1e-12
    assert any("removed 2 degenerate/duplicate faces" in w for w in warnings)


def test_validate_open_mesh_warns():
    box = trimesh.creation.box()
    mesh = trimesh.Trimesh(vertices=box.vertices, faces=box.faces[1:], process=False)
    warnings = validate_mesh(mesh, "open.obj")
    assert any("not watertight" in w and "open.obj" in w for w in warnings)


def test_validate_several_parts_warns():
    a = trimesh.creation.box()
    b = trimesh.creation.box()
    b.apply_translation([3, 0, 0])
    warnings = validate_mesh(trimesh.util.concatenate([a, b]), "two")
    assert any("2 disconnected parts" in w for w in warnings)


@pytest.mark.parametrize(
    "vertices, faces, message",
    [
        (np.zeros((0, 3)), np.zeros((0, 3), dtype=int), "no vertices"),
        (np.eye(3), np.zeros((0, 3), dtype=int), "no faces"),
        ([[0, 0, 0], [1, 0, 0], [np.nan, 1, 0]], [[0, 1, 2]], "non-finite"),
        ([[0, 0, 0], [1, 0, 0], [np.inf, 1, 0]], [[0, 1, 2]], "non-finite"),
        ([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 1, 2]], "zero surface area"),
    ],
)
def test_validate_errors(vertices, faces, message):
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
    with pytest.raises(TactbenchError, match=message) as info:
        validate_mesh(mesh, "bad.obj")
    text = str(info.value)
    assert "bad.obj" in text and "\n" not in text


def test_validate_merges_uv_seams_by_position():
    box = trimesh.creation.box()
    tri = box.vertices[box.faces].reshape(-1, 3)
    uv = np.random.default_rng(1).random((len(tri), 2))
    mesh = trimesh.Trimesh(
        vertices=tri,
        faces=np.arange(len(tri)).reshape(-1, 3),
        visual=trimesh.visual.TextureVisuals(uv=uv),
        process=False,
    )
    assert validate_mesh(mesh, "textured.obj") == []
    assert len(mesh.vertices) == 8 and mesh.is_watertight
