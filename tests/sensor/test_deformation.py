"""Gel deformation: contact preserved, bounds, smooth monotone falloff, crop exactness."""

import cv2
import numpy as np
import pytest

from tactbench.errors import TactbenchError
from tactbench.sensor.deformation import DeformationConfig, deform_gel, nonzero_box, scaled_kernel
from tactbench.sensor.physical import ball_press_height
from tactbench.sensor.presets import get_sensor

SENSOR = get_sensor("gelsight-mini")
CFG = DeformationConfig()


def _reference(height, press_depth, cfg, width):
    """Full-image transcription of Taxim's deformApprox (no crop)."""
    z = height.astype(np.float32).copy()
    mask = z > cfg.contact_scale * press_depth
    for k in cfg.kernel_sizes:
        k = scaled_kernel(k, width, cfg)
        z = cv2.GaussianBlur(z, (k, k), 0)
        z[mask] = height[mask]
    k = scaled_kernel(cfg.final_kernel, width, cfg)
    return cv2.GaussianBlur(z, (k, k), 0)


def test_kernel_scaling():
    assert [scaled_kernel(k, 640, CFG) for k in CFG.kernel_sizes] == [201, 101, 51, 21, 11, 5]
    at_320 = [scaled_kernel(k, 320, CFG) for k in CFG.kernel_sizes]
    assert at_320 == [101, 51, 27, 11, 7, 3]
    assert all(k % 2 == 1 and k >= 3 for k in at_320 + [scaled_kernel(5, 64, CFG)])


@pytest.mark.parametrize("radius,depth", [(2e-3, 1e-3), (2e-3, 0.5e-3), (5e-3, 2e-3)])
def test_single_ball_press(radius, depth):
    cx, cy = 150.3, 110.7
    h = ball_press_height(SENSOR, (cx, cy), radius, depth)
    g = deform_gel(h, depth, CFG)
    assert g.dtype == np.float32 and g.shape == h.shape
    assert g.min() >= 0.0 and g.max() <= depth
    contact = h > CFG.contact_scale * depth
    err = np.abs(g - h)[contact] / depth
    assert err.max() < 0.03 and err.mean() < 0.005  # only the final small blur changes it
    # The gel outside the contact is lifted (smooth falloff), and it falls monotonically.
    a = np.sqrt(2 * radius * depth - depth ** 2) / SENSOR.pixel_size
    rr, cc = np.mgrid[:SENSOR.rows, :SENSOR.cols]
    ring = np.abs(np.hypot(rr - cy, cc - cx) - (a + 5)) < 1
    assert g[ring].min() > 0.05 * depth
    for angle in np.linspace(0, 2 * np.pi, 16, endpoint=False):
        t = np.arange(a + 1, 400, 0.5)
        x, y = cx + t * np.cos(angle), cy + t * np.sin(angle)
        ok = (x >= 0) & (x <= SENSOR.cols - 1) & (y >= 0) & (y <= SENSOR.rows - 1)
        prof = cv2.remap(g, x[ok].astype(np.float32)[None], y[ok].astype(np.float32)[None],
                         cv2.INTER_LINEAR)[0]
        assert np.diff(prof).max() <= 1e-9 * depth
    # Smooth: no step between neighbouring pixels outside the contact.
    outside = h == 0
    step = np.abs(np.diff(g, axis=1))[outside[:, 1:]].max()
    assert step < 0.1 * depth


@pytest.mark.parametrize("centre", [(160.0, 120.0), (5.0, 230.0), (300.0, 10.0)])
def test_crop_gives_the_full_image_result(centre):
    h = ball_press_height(SENSOR, centre, 2e-3, 1e-3)
    np.testing.assert_allclose(deform_gel(h, 1e-3, CFG), _reference(h, 1e-3, CFG, 320),
                               atol=1e-9)


def test_two_contacts_and_zero_map():
    h = np.maximum(ball_press_height(SENSOR, (80.0, 120.0), 2e-3, 1e-3),
                   ball_press_height(SENSOR, (240.0, 120.0), 2e-3, 0.8e-3))
    np.testing.assert_allclose(deform_gel(h, 1e-3, CFG), _reference(h, 1e-3, CFG, 320),
                               atol=1e-9)
    zero = np.zeros((SENSOR.rows, SENSOR.cols), np.float32)
    np.testing.assert_array_equal(deform_gel(zero, 1e-3, CFG), zero)


def test_bad_input():
    h = np.zeros((10, 10), np.float32)
    with pytest.raises(TactbenchError, match="positive"):
        deform_gel(h, 0.0, CFG)
    h[2, 2] = np.nan
    with pytest.raises(TactbenchError, match="NaN"):
        deform_gel(h, 1e-3, CFG)
    with pytest.raises(TactbenchError, match="shape"):
        deform_gel(np.zeros((2, 3, 4)), 1e-3, CFG)


@pytest.mark.parametrize("dtype", [np.float32, np.float64, bool])
def test_nonzero_box_matches_numpy(dtype):
    rng = np.random.default_rng(4)
    for _ in range(30):
        h = np.zeros((int(rng.integers(1, 40)), int(rng.integers(1, 50))))
        k = int(rng.integers(0, 4))
        h[rng.integers(0, h.shape[0], k), rng.integers(0, h.shape[1], k)] = rng.uniform(-1, 1, k)
        h = h.astype(dtype)
        margin = int(rng.integers(0, 5))
        rows, cols = np.flatnonzero(h.any(axis=1)), np.flatnonzero(h.any(axis=0))
        want = None if rows.size == 0 else (
            max(rows[0] - margin, 0), min(rows[-1] + margin + 1, h.shape[0]),
            max(cols[0] - margin, 0), min(cols[-1] + margin + 1, h.shape[1]))
        assert nonzero_box(h, margin) == want
        flipped = nonzero_box(h[:, ::-1], margin)  # a strided view
        assert flipped == (None if want is None else
                           (want[0], want[1], h.shape[1] - want[3], h.shape[1] - want[2]))
