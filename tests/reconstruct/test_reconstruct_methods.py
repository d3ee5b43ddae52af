"""The reference baselines (hull, poisson), configs/profiles and the method rules."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest
import trimesh

from reconstruct.methods.base import Method
from reconstruct.methods.hull import HullConfig, HullMethod, convex_hull
from reconstruct.methods.poisson import PoissonConfig, PoissonMethod
from reconstruct.observations import TactileObservations

PKG = Path(__file__).resolve().parents[2] / "reconstruct"


@pytest.fixture(scope="module")
def obs(sphere_touches, tiny_sensor) -> TactileObservations:
    return TactileObservations.from_touches(sphere_touches, tiny_sensor.to_dict())


def test_hull_is_the_convex_hull_of_the_contact_points(obs, sphere_radius):
    mesh = HullMethod().reconstruct(obs, "a sphere", 0, HullConfig())
    assert mesh.is_watertight and mesh.volume > 0  # closed, outward faces
    # every vertex is a contact point, every contact point is inside or on the hull
    points = {tuple(p) for p in obs.points}
    assert all(tuple(v) in points for v in mesh.vertices)
    assert (mesh.nearest.signed_distance(obs.points[::11]) > -1e-9).all()
    sphere_volume = 4 / 3 * np.pi * sphere_radius**3
    assert 0.5 * sphere_volume < mesh.volume < sphere_volume


def test_hull_needs_a_volume():
    with pytest.raises(ValueError, match="at least 4"):
        convex_hull(np.zeros((3, 3)))
    flat = np.random.default_rng(0).random((20, 3)) * [1, 1, 0]
    with pytest.raises(ValueError, match="coplanar"):
        convex_hull(flat)


def test_poisson_is_near_the_surface_and_deterministic(obs, sphere_radius):
    cfg = PoissonConfig.profile("cpu-fast")
    a = PoissonMethod().reconstruct(obs, "a sphere", 5, cfg)
    b = PoissonMethod().reconstruct(obs, "a sphere", 5, cfg)
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)
    assert len(a.faces) >= cfg.min_faces and not a.metadata.get("notes")
    r = np.linalg.norm(a.vertices, axis=1)
    assert np.median(np.abs(r - sphere_radius)) < 0.1 * sphere_radius
    assert len(a.split(only_watertight=False)) == 1  # largest component only


def test_poisson_falls_back_to_the_hull_and_says_so(obs):
    pick = np.arange(9) * (len(obs.points) // 9)  # 9 points spread over the touches
    few = dataclasses.replace(obs, points=obs.points[pick], point_normals=obs.point_normals[pick])
    mesh = PoissonMethod().reconstruct(few, "", 0, PoissonConfig())
    assert len(mesh.faces) > 0
    assert mesh.metadata["notes"] == [
        "poisson failed (only 9 contact points); fell back to the convex hull"]
    with pytest.raises(ValueError, match="Poisson reconstruction failed: only 9"):
        PoissonMethod().reconstruct(few, "", 0, PoissonConfig(fallback="fail"))
    flat = dataclasses.replace(few, points=few.points * [1, 1, 0])
    with pytest.raises(ValueError, match="and so did the convex-hull fallback"):
        PoissonMethod().reconstruct(flat, "", 0, PoissonConfig())


@pytest.mark.parametrize("cls", [HullMethod, PoissonMethod])
def test_methods_follow_the_protocol_and_have_both_profiles(cls):
    m = cls()
    assert isinstance(m, Method) and m.name in ("hull", "poisson")
    profiles = m.config_cls.profiles()
    assert {"cpu-fast", "paper"} <= set(profiles)
    cfg = profiles["cpu-fast"]
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.max_points = 1  # type: ignore[misc]
    assert m.config_cls.__doc__ and all(f.name in m.config_cls.__doc__
                                        for f in dataclasses.fields(cfg))


def test_reconstruct_reads_no_ground_truth_and_imports_only_the_schema():
    for path in PKG.rglob("*.py"):
        text = path.read_text()
        assert "mesh_world" not in text and "ObjectRecord" not in text, path
        for mod in re.findall(r"^\s*(?:from|import) (tactbench[\w.]*)", text, re.M):
            allowed = ["tactbench.dataset", "tactbench.errors", "tactbench.assets",
                       "tactbench.images"]
            if path.stem.startswith(("train", "data")):  # training corpora of priors/baselines
                allowed.append("tactbench.shapes")
            assert mod in allowed, (path, mod)


def test_hull_of_a_cube_is_exact():
    cube = trimesh.creation.box([1, 1, 1])
    pts = np.concatenate([cube.vertices, np.random.default_rng(1).uniform(-0.4, 0.4, (50, 3))])
    mesh = convex_hull(pts)
    assert mesh.volume == pytest.approx(1.0, rel=1e-12) and len(mesh.vertices) == 8
