"""NeuS rendering along arbitrary rays against analytic spheres, planes and boxes."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import torch
from render_fields import BoxSDF, PlaneSDF, SphereSDF

from reconstruct.geometry import GridSDF, SceneBound
from reconstruct.render import (
    PROFILES,
    NeuSConfig,
    Rays,
    get_profile,
    inv_s_from_variance,
    ray_sphere_interval,
    render_rays,
)
from tactbench.errors import TactbenchError

CENTRE = np.array([0.03, -0.02, 0.05])
R = 0.05
BOUND_R = 0.08
CFG = PROFILES["cpu-fast"]
MODES = ("composite", "surface")


def _rays_at(offsets: torch.Tensor, seed: int) -> tuple[Rays, torch.Tensor]:
    """Rays from 0.15 m away in random directions whose closest approach to the centre is
    ``offsets`` (N,)."""
    g = torch.Generator().manual_seed(seed)
    n = offsets.shape[0]
    c = torch.tensor(CENTRE, dtype=torch.float32)
    back = torch.nn.functional.normalize(torch.randn(n, 3, generator=g), dim=1)
    side = torch.nn.functional.normalize(torch.linalg.cross(back, torch.randn(n, 3, generator=g)),
                                         dim=1)
    origins = c + 0.15 * back + offsets[:, None] * side
    dirs = -back
    rays = Rays(origins, dirs, torch.zeros(n), torch.full((n,), math.inf))
    return ray_sphere_interval(rays, CENTRE, BOUND_R), c


def _analytic_hit(rays: Rays, c: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    oc = rays.origins - c
    b = (oc * rays.directions).sum(1)
    t = -b - torch.sqrt(b * b - ((oc * oc).sum(1) - R * R))
    return t, torch.nn.functional.normalize(rays.at(t) - c, dim=1)


@pytest.mark.parametrize("inv_s", [1e5, 1e4])
@pytest.mark.parametrize("mode", MODES)
def test_sphere_depth_normal_opacity_match_analytic(inv_s, mode):
    g = torch.Generator().manual_seed(1)
    rays, c = _rays_at(torch.rand(500, generator=g) * 0.95 * R, seed=2)
    cfg = replace(CFG, normals=mode)
    out = render_rays(SphereSDF(CENTRE, R), rays, torch.tensor(inv_s), cfg, BOUND_R)
    out = {k: v.detach() for k, v in out.items()}
    t, n = _analytic_hit(rays, c)
    assert float((out["opacity"] - 1).abs().max()) < 1e-3
    assert float((out["depth"] - t).abs().max()) < 1e-4
    assert float((out["t_surface"] - t).abs().max()) < 1e-4
    cos = torch.nn.functional.cosine_similarity(out["normal"], n, dim=1)
    assert float(torch.rad2deg(torch.acos(cos.clamp(max=1))).max()) < 1.0
    assert "z_depth" not in out  # these rays come from no camera


def test_missing_rays_are_transparent_and_unsampled_far_ones_cost_nothing():
    g = torch.Generator().manual_seed(3)
    offsets = R + 0.5e-3 + torch.rand(300, generator=g) * 0.025
    rays, _ = _rays_at(offsets, seed=4)
    out = render_rays(SphereSDF(CENTRE, R), rays, 1e5, CFG, BOUND_R)
    assert float(out["opacity"].detach().max()) < 1e-3
    assert bool(torch.isinf(out["t_surface"]).all())
    # rays whose closest approach lies beyond the band get no samples at all
    band = CFG.band_min * BOUND_R
    assert bool((offsets[out["ray_index"]] - R < band + 1e-4).all())
    assert out["points"].shape == (out["ray_index"].numel(), CFG.band_samples + 1, 3)


@pytest.mark.parametrize("mode", MODES)
def test_depth_gradient_wrt_radius_is_minus_one_through_centre(mode):
    field = SphereSDF(CENTRE, R)
    rays, _ = _rays_at(torch.zeros(3), seed=5)
    inv_s = torch.tensor(3e4, requires_grad=True)
    out = render_rays(field, rays, inv_s, replace(CFG, normals=mode), BOUND_R)
    out["depth"][0].backward()
    assert abs(float(field.radius.grad) + 1.0) < 0.01
    assert inv_s.grad is not None and math.isfinite(float(inv_s.grad))
    # normals respond to the field: moving the centre sideways by dc moves the hit point
    # along the ray, and its normal's component towards the ray changes by -dc / r
    field.zero_grad()
    rays, c = _rays_at(torch.tensor([0.6 * R]), seed=6)
    out = render_rays(field, rays, 3e4, replace(CFG, normals=mode), BOUND_R)
    side = torch.nn.functional.normalize(rays.origins[0] - c - (rays.origins[0] - c)
                                         @ rays.directions[0] * rays.directions[0], dim=0)
    (out["normal"][0] @ side).backward()
    want = -1.0 / R  # n.side = (x - c).side / r = (offset - dc) / r
    got = float(field.centre.grad @ side)
    assert abs(got - want) < 0.05 * abs(want)


def test_soft_sharpness_blurs_but_grazing_rays_get_gradient():
    field = SphereSDF(CENTRE, R)
    rays, _ = _rays_at(torch.tensor([0.0, R * 1.02]), seed=6)
    variance = torch.tensor(CFG.variance_init, requires_grad=True)
    out = render_rays(field, rays, inv_s_from_variance(variance, BOUND_R), CFG, BOUND_R)
    opacity = out["opacity"].detach()
    assert 0.9 < float(opacity[0]) <= 1.0 + 1e-6
    assert 1e-3 < float(opacity[1]) < 0.9  # blurry silhouette: partly opaque
    out["opacity"][1].backward()
    assert float(field.radius.grad) > 0  # growing the sphere covers the grazing ray


def test_eval_is_deterministic_and_jitter_is_seeded_and_still_accurate():
    g = torch.Generator().manual_seed(7)
    rays, c = _rays_at(torch.rand(200, generator=g) * 0.9 * R, seed=8)
    field = SphereSDF(CENTRE, R)
    a = render_rays(field, rays, 1e5, CFG, BOUND_R)
    b = render_rays(field, rays, 1e5, CFG, BOUND_R)
    assert torch.equal(a["depth"], b["depth"]) and torch.equal(a["points"], b["points"])
    j1 = render_rays(field, rays, 1e5, CFG, BOUND_R, generator=torch.Generator().manual_seed(1))
    j2 = render_rays(field, rays, 1e5, CFG, BOUND_R, generator=torch.Generator().manual_seed(1))
    assert torch.equal(j1["points"], j2["points"])
    assert not torch.equal(j1["points"], a["points"])
    t, _ = _analytic_hit(rays, c)
    assert float((j1["depth"].detach() - t).abs().max()) < 1e-4


def test_box_corner_rays_and_ray_starting_inside():
    box = BoxSDF([0.0, 0.0, 0.0], [0.03, 0.02, 0.04])
    n = 50
    g = torch.Generator().manual_seed(9)
    xy = (torch.rand(n, 2, generator=g) - 0.5) * torch.tensor([0.05, 0.03])
    origins = torch.cat([xy, torch.full((n, 1), 0.1)], dim=1)
    dirs = torch.tensor([0.0, 0.0, -1.0]).expand(n, 3)
    rays = ray_sphere_interval(Rays(origins, dirs, torch.zeros(n), torch.full((n,), 1.0)),
                               np.zeros(3), 0.09)
    out = {k: v.detach() for k, v in render_rays(box, rays, 1e5, CFG, 0.09).items()}
    assert float((out["depth"] - (0.1 - 0.04)).abs().max()) < 1e-4
    assert float((out["normal"] - torch.tensor([0.0, 0.0, 1.0])).abs().max()) < 1e-3
    # NeuS counts entering crossings only: a ray starting inside renders nothing, but the
    # tracer reports the surface at its start
    inside = Rays(torch.zeros(1, 3), dirs[:1], torch.zeros(1), torch.full((1,), 0.09))
    o = {k: v.detach() for k, v in render_rays(box, inside, 1e5, CFG, 0.09).items()}
    assert float(o["opacity"][0]) < 1e-6 and float(o["t_surface"][0]) == 0.0


def test_empty_intervals_and_bad_inputs():
    rays = Rays(torch.zeros(4, 3), torch.tensor([[1.0, 0, 0]]).expand(4, 3), torch.ones(4),
                torch.ones(4))
    out = render_rays(PlaneSDF([0, 0, 0], [1, 0, 0]), rays, 1e4, CFG, 0.1)
    assert out["ray_index"].numel() == 0 and float(out["opacity"].abs().sum()) == 0
    with pytest.raises(TactbenchError):
        render_rays(PlaneSDF([0, 0, 0], [1, 0, 0]), rays, 0.0, CFG, 0.1)
    with pytest.raises(TactbenchError):
        get_profile("gpu")
    with pytest.raises(TactbenchError):
        NeuSConfig(band_min=0.5, band_max=0.1)
    assert set(PROFILES) == {"paper", "cpu-fast"}


@pytest.mark.parametrize("mode", MODES)
def test_tracing_a_grid_copy_renders_the_same_sphere(mode):
    """Sphere tracing a 48^3 GridSDF copy, then rendering the field itself around the hit:
    the same depth and normals as tracing the field, and gradients still reach the field."""
    g = torch.Generator().manual_seed(1)
    rays, c = _rays_at(torch.rand(300, generator=g) * 0.95 * R, seed=2)
    cfg = replace(CFG, normals=mode)
    sphere = SphereSDF(CENTRE, R)
    grid = GridSDF.sample(sphere.sdf, SceneBound(CENTRE, BOUND_R), 48)
    base = render_rays(sphere, rays, torch.tensor(1e4), cfg, BOUND_R)
    out = render_rays(sphere, rays, torch.tensor(1e4), cfg, BOUND_R, tracer=grid)
    t, _ = _analytic_hit(rays, c)
    assert float((out["depth"].detach() - t).abs().max()) < 1e-4
    assert float((out["opacity"].detach() - base["opacity"].detach()).abs().max()) < 1e-3
    base["depth"].sum().backward()
    expected = float(sphere.radius.grad)
    sphere.radius.grad = None
    out["depth"].sum().backward()
    assert expected < -len(t) and float(sphere.radius.grad) == pytest.approx(expected, rel=1e-3)


def test_grid_sdf_interpolates_trilinearly():
    """A plane's SDF is reproduced exactly near its zero level, within a cell's change of it
    far away (sampled exactly only near the surface), and clamped outside the cube."""
    bound = SceneBound(CENTRE, BOUND_R)
    a = torch.tensor([0.3, -0.5, 0.8]) / math.sqrt(0.98)
    c = torch.tensor(CENTRE, dtype=torch.float32)
    grid = GridSDF.sample(lambda x: (x - c) @ a, bound, 33)
    x = c + (torch.rand(2000, 3, generator=torch.Generator().manual_seed(0)) * 2 - 1) * BOUND_R
    err, f = (grid.sdf(x) - (x - c) @ a).abs(), ((x - c) @ a).abs()
    cell = 2 * BOUND_R / 32
    assert float(err[f < 2 * cell].max()) < 1e-6 and float(err.max()) < 2 * cell
    far = c[None] + torch.tensor([[2 * BOUND_R, 0, 0]])
    edge = c[None] + torch.tensor([[BOUND_R, 0, 0]])
    assert float(grid.sdf(far)) == pytest.approx(float(grid.sdf(edge)), abs=1e-7)
