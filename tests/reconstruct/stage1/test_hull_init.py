"""reconstruct.stage1.hull_init: the hull SDF of a point cloud, its weights and the initial fit."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from reconstruct.geometry import SceneBound, SDFField, get_sdf_profile
from reconstruct.stage1 import InitConfig, OptimiserConfig
from reconstruct.stage1.hull_init import HullSDF, fit_hull, hull_for
from tactbench.errors import TactbenchError

HALF = 0.04  # a cube of side 8 cm, sampled densely on its faces


def cube_points(n: int = 6000, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    p = rng.uniform(-HALF, HALF, (n, 3))
    axis = rng.integers(0, 3, n)
    p[np.arange(n), axis] = np.where(rng.random(n) < 0.5, -HALF, HALF)
    return p


@pytest.fixture(scope="module")
def hull() -> HullSDF:
    return HullSDF.from_points(cube_points(), seed=0, near=0.005, far=0.015)


def test_hull_sdf_is_exact_inside_and_a_lower_bound_outside(hull):
    inside = torch.tensor([[0.0, 0.0, 0.0], [0.03, 0.0, 0.0], [0.01, -0.02, 0.035]])
    true_in = -(HALF - inside.abs().max(dim=1).values)  # distance to the nearest face
    torch.testing.assert_close(hull.sdf(inside), true_in, atol=2e-4, rtol=0)
    outside = torch.tensor([[0.06, 0.0, 0.0], [0.05, 0.05, 0.0]])
    true_out = torch.tensor([0.02, np.sqrt(2) * 0.01], dtype=torch.float32)
    got = hull.sdf(outside)
    assert torch.all(got <= true_out + 2e-4) and got[0] == pytest.approx(0.02, abs=2e-4)


def test_hull_surface_samples_lie_on_the_cube(hull):
    s = hull.surface.numpy()
    assert len(s) == 50000
    # merged facets (Qhull's 0.1 mm centrum radius) and the sampled points cutting the cube's
    # edges put the hull a little inside the cube; measured: median 0.05 mm, max 1.2 mm
    off = HALF - np.abs(s).max(axis=1)
    assert np.median(off) < 1e-4 and np.percentile(off, 99) < 1e-3 and off.max() < 2e-3


def test_weights_ramp_from_near_to_far(hull):
    on = torch.tensor([[HALF, 0.0, 0.0]])  # on the touched surface
    off = torch.tensor([[HALF + 0.01, 0.0, 0.0], [HALF + 0.1, 0.0, 0.0]])
    w = hull.weight(torch.cat([on, off]))
    assert w[0] == 0.0 and 0.3 < w[1] < 0.6 and w[2] == 1.0


def test_samples_are_seeded_half_in_the_cube_half_near_the_hull(hull):
    bound = SceneBound(np.zeros(3), 0.1)
    a = hull.sample(1000, bound, 0.001, torch.Generator().manual_seed(1))
    b = hull.sample(1000, bound, 0.001, torch.Generator().manual_seed(1))
    assert torch.equal(a, b) and a.shape == (1000, 3)
    assert float(a[:500].abs().max()) <= 0.1
    near = hull.sdf(a[500:]).abs()
    assert float(near.median()) < 0.002


def test_fit_hull_brings_the_field_to_the_hull(hull):
    bound = SceneBound(np.zeros(3), 0.1)
    field = SDFField(get_sdf_profile("cpu-fast"), bound, seed=0)
    g = torch.Generator().manual_seed(0)
    x = hull.sample(4000, bound, 0.005, torch.Generator().manual_seed(9))
    before = hull.loss(field, x, weighted=False).item()
    final = fit_hull(field, hull, InitConfig(steps=150), OptimiserConfig(), g)
    after = hull.loss(field, x, weighted=False).item()
    # measured: 0.078 -> 0.0023 bound radii (0.23 mm at this 10 cm bound)
    assert after < 0.1 * before and final < 0.01 and after < 0.01


def test_hull_is_built_only_when_used_and_flat_points_are_refused():
    pts = cube_points(500)
    assert hull_for(pts, InitConfig(kind="sphere", steps=0), 0.0, 0) is None
    assert hull_for(pts, InitConfig(kind="sphere", steps=0), 1.0, 0) is not None
    flat = pts.copy()
    flat[:, 2] = 0.0
    with pytest.raises(TactbenchError, match="span no volume"):
        HullSDF.from_points(flat, seed=0)
