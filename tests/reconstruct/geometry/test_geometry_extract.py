"""Marching-cubes extraction: world frame, accuracy, winding, empty and multi-part fields."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from reconstruct.geometry import (
    SceneBound,
    SDFField,
    extract_mesh,
    get_sdf_profile,
    sample_grid,
    sample_grid_near,
)
from reconstruct.geometry.extract import _winding_inward, mesh_volume
from tactbench.errors import TactbenchError

CENTRE = np.array([0.3, -0.12, 0.07])
BOUND = SceneBound(CENTRE, 0.1)
R = 0.06


def sphere_sdf(centre: np.ndarray, radius: float):
    c = torch.tensor(centre, dtype=torch.float32)
    return lambda x: (x - c).norm(dim=1) - radius


def test_sphere_is_watertight_accurate_and_outward():
    mesh = extract_mesh(sphere_sdf(CENTRE, R), BOUND, resolution=64)
    assert mesh.is_watertight and len(mesh.split(only_watertight=False)) == 1
    r = np.linalg.norm(mesh.vertices - CENTRE, axis=1)
    assert abs(r.mean() - R) / R < 0.01 and np.abs(r - R).max() / R < 0.01
    assert mesh.volume > 0  # outward faces
    assert mesh.volume == pytest.approx(4 / 3 * np.pi * R**3, rel=0.03)
    np.testing.assert_allclose(mesh.centroid, CENTRE, atol=1e-3 * R)
    # face normals point along increasing SDF (radially outward here)
    radial = mesh.triangles_center - CENTRE
    assert np.all(np.einsum("ij,ij->i", mesh.face_normals, radial) > 0)


def test_winding_follows_the_sdf_sign():
    """A field positive inside the ball: its "outside" is the ball, so normals point inward."""
    f = sphere_sdf(CENTRE, R)
    mesh = extract_mesh(lambda x: -f(x), BOUND, resolution=32)
    assert mesh.volume < 0
    radial = mesh.triangles_center - CENTRE
    assert np.all(np.einsum("ij,ij->i", mesh.face_normals, radial) < 0)
    # the winding check itself: it flags an inverted mesh and passes a correct one
    step = 2 * BOUND.radius / 31
    assert not _winding_inward(mesh, lambda x: -f(x), step)
    flipped = mesh.copy()
    flipped.invert()
    assert _winding_inward(flipped, lambda x: -f(x), step)
    assert not _winding_inward(flipped, f, step)


def test_no_zero_crossing_gives_an_empty_mesh():
    mesh = extract_mesh(lambda x: torch.ones(len(x)), BOUND, resolution=16)
    assert len(mesh.vertices) == 0 and len(mesh.faces) == 0
    assert len(extract_mesh(lambda x: -torch.ones(len(x)), BOUND, resolution=16).faces) == 0


def test_largest_component_option():
    a = sphere_sdf(CENTRE + [0.04, 0, 0], 0.04)
    b = sphere_sdf(CENTRE - [0.05, 0, 0], 0.02)

    def two(x):
        return torch.minimum(a(x), b(x))

    both = extract_mesh(two, BOUND, resolution=48)
    assert len(both.split(only_watertight=False)) == 2
    big = extract_mesh(two, BOUND, resolution=48, largest_only=True)
    assert big.is_watertight and big.volume == pytest.approx(4 / 3 * np.pi * 0.04**3, rel=0.05)


def test_chunking_and_grid_layout():
    f = sphere_sdf(CENTRE, R)
    v1 = sample_grid(f, BOUND, resolution=9, chunk=7)
    v2 = sample_grid(f, BOUND, resolution=9)
    np.testing.assert_array_equal(v1, v2)
    lo = CENTRE - 0.1
    # vertex (i, j, k) sits at lo + (i, j, k) * 2 r / (res - 1)
    assert v1[8, 0, 4] == pytest.approx(np.linalg.norm(lo + [0.2, 0, 0.1] - CENTRE) - R, abs=1e-6)


def test_field_at_init_extracts_its_bias_sphere():
    field = SDFField(get_sdf_profile("cpu-fast"), BOUND)
    mesh = extract_mesh(field.sdf, BOUND, resolution=32, chunk=4096)
    r = np.linalg.norm(mesh.vertices - CENTRE, axis=1)
    assert mesh.is_watertight and mesh.volume > 0
    assert np.abs(r - 0.5 * BOUND.radius).max() < 0.02 * 0.5 * BOUND.radius


def test_non_finite_sdf_raises():
    with pytest.raises(TactbenchError, match="NaN"):
        extract_mesh(lambda x: torch.full((len(x),), float("nan")), BOUND, resolution=8)
    with pytest.raises(TactbenchError):
        extract_mesh(sphere_sdf(CENTRE, R), BOUND, resolution=1)


@pytest.mark.parametrize("res", [33, 48])
def test_near_sampling_gives_the_full_grid_mesh(res):
    """Two spheres (one merged blob at 48) and a small one: exact values wherever a cell may
    cross the level (and within the margin of it), same signs everywhere, same mesh."""
    def f(x):
        a = (x - torch.tensor(CENTRE, dtype=torch.float32)).norm(dim=1) - 0.05
        b = (x - torch.tensor(CENTRE + [0.06, 0, 0], dtype=torch.float32)).norm(dim=1) - 0.01
        return torch.minimum(a, b)

    full = sample_grid(f, BOUND, res)
    for level, margin in ((0.0, 0.0), (-0.004, 0.02)):
        near = sample_grid_near(f, BOUND, res, level, margin=margin)
        assert np.array_equal(full > level, near > level)
        step = 2 * BOUND.radius / (res - 1)
        close = np.abs(full - level) < 2 * step + margin
        assert close.any() and np.array_equal(full[close], near[close])
        assert margin or (near != full).mean() > 0.3  # most of the cube was not evaluated
        a = mesh_volume(full, CENTRE - 0.1, step, level)
        b = mesh_volume(near, CENTRE - 0.1, step, level)
        assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)


def test_keep_components_keeps_parts_above_a_fraction_of_the_largest():
    import trimesh

    from reconstruct.geometry.extract import keep_components

    big = trimesh.creation.icosphere(3)  # 1280 faces
    mid = trimesh.creation.icosphere(2).apply_translation([3.0, 0, 0])  # 320 faces (25 %)
    speck = trimesh.creation.icosphere(0).apply_translation([-3.0, 0, 0])  # 20 faces (1.6 %)
    mesh = trimesh.util.concatenate([speck, big, mid])
    faces = {f: len(keep_components(mesh, f).faces) for f in (1.0, 0.25, 0.01, 0.0)}
    assert faces == {1.0: 1280, 0.25: 1600, 0.01: 1620, 0.0: 1620}
