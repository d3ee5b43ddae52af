"""The DST Poisson solver: analytic height maps recovered from their exact gradients."""

import numpy as np

from reconstruct.perception.poisson import integrate_gradients, normals_from_gradients

H, W = 120, 160


def _cap(radius: float = 60.0, depth: float = 8.0):
    """A spherical cap (pixels) off the image centre, its exact gradients and normals."""
    r, c = np.mgrid[0:H, 0:W].astype(float)
    x, y = c - 80.7, r - 60.3
    rho2 = x * x + y * y
    inside = rho2 < radius**2 - (radius - depth) ** 2
    root = np.sqrt(np.maximum(radius**2 - rho2, 1e-12))
    h = np.where(inside, root - (radius - depth), 0.0)
    gx, gy = np.where(inside, -x / root, 0.0), np.where(inside, -y / root, 0.0)
    normal = np.stack([x, y, -root], -1) / radius
    return h, gx, gy, normal, inside


def test_sphere_cap_from_exact_gradients():
    h, gx, gy, _, _ = _cap()
    got = integrate_gradients(gx, gy)
    # measured: max error 1.5 % of the cap height (at the rim, where the slope jumps), mean 0.08 %
    assert np.abs(got - h).max() < 0.025 * h.max()
    assert np.abs(got - h).mean() < 0.002 * h.max()


def test_smooth_bump_is_recovered_almost_exactly():
    r, c = np.mgrid[0:H, 0:W].astype(float)
    h = 5.0 * np.exp(-((c - 70) ** 2 + (r - 55) ** 2) / (2 * 12.0**2))
    gx = -(c - 70) / 12.0**2 * h
    gy = -(r - 55) / 12.0**2 * h
    assert np.abs(integrate_gradients(gx, gy) - h).max() < 0.01 * h.max()


def test_no_gradient_no_height_and_small_arrays():
    assert not integrate_gradients(np.zeros((9, 7)), np.zeros((9, 7))).any()
    assert integrate_gradients(np.ones((2, 5)), np.ones((2, 5))).shape == (2, 5)


def test_normals_of_the_cap_point_out_of_the_ball():
    _, gx, gy, normal, inside = _cap()
    n = normals_from_gradients(gx, gy)
    assert np.allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-6)
    cos = (n[inside] * normal[inside]).sum(-1)
    assert cos.min() > 0.9999 and (n[..., 2] < 0).all()
