"""reconstruct.stage1.guided_views: what SDS sees, on an analytic sphere and a fitted field."""

from __future__ import annotations

import numpy as np
import torch
from analytic_touches import TrueSphere
from scipy.spatial import cKDTree
from sphere_scene import CENTRE, R

from reconstruct.geometry import SceneBound
from reconstruct.guidance import ViewConfig
from reconstruct.render import get_profile, inv_s_from_variance, object_fov, orbit_cameras
from reconstruct.stage1 import Stage1Config, make_field
from reconstruct.stage1.guided_views import guidance_images
from reconstruct.stage1.near_touches import touch_weight

MARGIN = 1.5


def test_touch_weight_ramps_from_near_to_far():
    tree = cKDTree(np.zeros((1, 3)))
    pts = np.array([[0.002, 0, 0], [0.01, 0, 0], [0.02, 0, 0], [0.0, 0, 0]])
    np.testing.assert_allclose(touch_weight(tree, pts, 0.005, 0.015), [0.0, 0.5, 1.0, 0.0])


def test_sphere_renders_as_a_disc_of_outward_normals():
    """A sphere of radius R in a bound of radius MARGIN x R: every covered pixel encodes a
    camera-facing unit normal, the rest is white, and the disc has the sphere's angular size
    from each orbit camera."""
    sphere = TrueSphere(R, CENTRE)
    bound = SceneBound(CENTRE, MARGIN * R)
    inv_s = inv_s_from_variance(torch.tensor(1.0), bound.radius)
    img = guidance_images(sphere, bound, inv_s, get_profile("cpu-fast"),
                          ViewConfig(count=2, size=32), MARGIN, torch.Generator().manual_seed(0))
    assert img.shape == (2, 3, 32, 32) and float(img.min()) >= 0 and float(img.max()) <= 1
    n = img * 2 - 1  # back to normals
    white = (img > 0.999).all(dim=1)
    covered = (n.norm(dim=1) - 1).abs() < 0.05
    assert float((white | covered).float().mean()) > 0.98  # measured: 1.0
    # OpenGL camera frame: normals face the camera (+z) at the disc's centre
    assert torch.all(n[:, 2, 15:17, 15:17] > 0.95)
    # the same cameras (the first draws of the generator): disc radius from their distance
    fov = object_fov(MARGIN)
    cams, _ = orbit_cameras(bound, 2, torch.Generator().manual_seed(0), size=32, fov_deg=fov)
    dist = (cams[:, :3, 3].double() - torch.tensor(CENTRE)).norm(dim=1).numpy()
    expect = np.tan(np.arcsin(R / dist)) / np.tan(np.radians(fov) / 2) * 16
    radius = np.sqrt((~white).float().sum(dim=(1, 2)).numpy() / np.pi)
    np.testing.assert_allclose(radius, expect, rtol=0.03)  # measured: within 0.7 %


def test_touch_mask_keeps_the_sds_gradient_off_the_touched_surface(obs):
    """With a mask wider than the object, no gradient leaves the opaque (surface) pixels; the
    image the prior sees is unchanged, and without the mask those pixels do carry gradient."""
    from reconstruct.render import render_pinhole

    cfg = Stage1Config()
    field, bound = make_field(obs, cfg, seed=0)
    renderer = cfg.renderer
    inv_s = inv_s_from_variance(torch.tensor(renderer.variance_init), bound.radius)
    cams, k = orbit_cameras(bound, 2, torch.Generator().manual_seed(3), size=16,
                            fov_deg=object_fov(cfg.bound_margin))
    with torch.no_grad():
        opaque = render_pinhole(field, cams, k, 16, 16, inv_s, renderer, bound)["opacity"] > 0.5
    opaque = opaque[:, None].float()
    grads = {}
    for name, mask in (("plain", (0.0, 0.0)), ("masked", (1e3, 2e3))):
        views = ViewConfig(count=2, size=16, touch_mask=mask)
        img = guidance_images(field, bound, inv_s, renderer, views, cfg.bound_margin,
                              torch.Generator().manual_seed(3), cKDTree(obs.points))
        grads[name] = (img.detach(), torch.autograd.grad((img * opaque).sum(),
                                                         field.encoding.table))
    torch.testing.assert_close(grads["masked"][0], grads["plain"][0])
    assert opaque.sum() > 20
    assert float(grads["plain"][1][0].abs().sum()) > 0
    assert float(grads["masked"][1][0].abs().sum()) == 0.0


def test_pixel_wide_normals_are_never_finer_than_the_field(obs):
    cfg = Stage1Config()
    field, bound = make_field(obs, cfg, seed=0)
    inv_s = inv_s_from_variance(torch.tensor(0.3), bound.radius)
    maps = {px: guidance_images(field, bound, inv_s, cfg.renderer,
                                ViewConfig(count=2, size=16, normal_px=px), cfg.bound_margin,
                                torch.Generator().manual_seed(1)).detach()
            for px in (0.0, 1e-6, 2.0)}
    torch.testing.assert_close(maps[1e-6], maps[0.0])  # floored at the field's own step
    assert (maps[2.0] - maps[0.0]).abs().max() > 1e-3
