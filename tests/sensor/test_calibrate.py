"""Ball-press calibration: circle detection, fit round trip on held-out presses."""

import numpy as np
import pytest

from tactbench.errors import TactbenchError
from tactbench.sensor.calibrate import (
    fit_calibration,
    random_presses,
    synthetic_calibration,
)
from tactbench.sensor.calibration import CalibrationTable, load_calibration
from tactbench.sensor.circles import find_contact_circle
from tactbench.sensor.deformation import DeformationConfig, deform_gel
from tactbench.sensor.make_default_calibration import main as make_default_main
from tactbench.sensor.optics import OpticsConfig, render_tactile
from tactbench.sensor.physical import PhysicalGelModel, ball_press_height, render_physical
from tactbench.sensor.presets import get_sensor

SENSOR = get_sensor("gelsight-mini")
MODEL = PhysicalGelModel()
R = 2e-3


@pytest.fixture(scope="module")
def fitted() -> tuple[CalibrationTable, dict]:
    return synthetic_calibration(SENSOR, n_images=40, seed=0)


def _background(rng=None):
    return render_physical(np.zeros((SENSOR.rows, SENSOR.cols)), SENSOR, MODEL, rng)


@pytest.mark.parametrize("cx,cy,depth", [(160.4, 120.6, 1e-3), (60.2, 50.9, 2e-3),
                                         (250.7, 180.1, 0.5e-3), (10.3, 120.2, 1e-3),
                                         (300.5, 20.7, 1.5e-3), (-5.0, 100.0, 1e-3)])
def test_find_contact_circle(cx, cy, depth):
    """Centre within 0.3 px and radius within 1.5 px, also for circles cut by the border."""
    rng = np.random.default_rng(3)
    bg = _background(rng)
    img = render_physical(ball_press_height(SENSOR, (cx, cy), R, depth), SENSOR, MODEL, rng)
    fx, fy, fr = find_contact_circle(img, bg)
    a = np.sqrt(2 * R * depth - depth ** 2) / SENSOR.pixel_size
    assert np.hypot(fx - cx, fy - cy) < 0.3
    assert abs(fr - a) < 1.5


def test_no_contact_is_a_clear_error():
    rng = np.random.default_rng(0)
    bg = _background(rng)
    with pytest.raises(TactbenchError, match="no contact blob"):
        find_contact_circle(_background(rng), bg)
    good = render_physical(ball_press_height(SENSOR, (160, 120), R, 1e-3), SENSOR, MODEL, rng)
    with pytest.raises(TactbenchError, match="press image 1: no contact blob"):
        fit_calibration([good, _background(rng)], bg, R, SENSOR)


def _heldout_mae(table, n, seed, deformed=False):
    """Mean |render_tactile - physical model| over contact pixels of held-out presses."""
    errs, zero = [], []
    for cx, cy, depth in random_presses(SENSOR, n, np.random.default_rng(seed)):
        h = ball_press_height(SENSOR, (cx, cy), R, depth)
        if deformed:
            h = deform_gel(h, depth, DeformationConfig())
        ref = render_physical(h, SENSOR, MODEL, None).astype(float)
        sim = render_tactile(h, table, SENSOR, OpticsConfig(noise_std=0.0), None)
        inside = h > 0
        errs.append(np.abs(sim[inside] - ref[inside]).mean())
        zero.append(np.abs(np.rint(table.background[inside]) - ref[inside]).mean())
    return float(np.mean(errs)), float(np.max(errs)), float(np.mean(zero))


def test_round_trip_on_heldout_presses(fitted):
    """Bound: measured held-out MAE 0.62-0.80 grey levels (40 presses, training seeds 0-2,
    two held-out seeds; worst single press 1.22). About 1/3 level of it is the rounding of two
    uint8 images, the rest direction-bin quantisation (3 deg), the quadratic fit of the cubic
    illumination terms and the 1-level noise of the training frames. A table that learned
    nothing (background only) is off by ~32 levels."""
    table, report = fitted
    mae, worst, zero = _heldout_mae(table, 6, seed=123)
    assert mae < 1.2 and worst < 1.6
    assert zero > 20.0 and mae < 0.05 * zero
    # The noise floor of the training frames (1 level + rounding) bounds the fit RMSE below.
    assert 0.8 < report["fit_rmse"] < 1.6
    assert report["centre_err_px_max"] < 0.3 and abs(report["radius_err_px_mean"]) < 1.0


def test_round_trip_generalises_to_deformed_gel(fitted):
    """Deformed gels (Gaussian falloff, slopes the ball presses never showed at those
    positions) stay close to the physical model: measured 0.56-0.60 levels (zero table 2.85,
    most of the lifted gel has slopes below a degree)."""
    mae, _, zero = _heldout_mae(fitted[0], 4, seed=7, deformed=True)
    assert mae < 1.2 and zero > 2 * mae


def test_round_trip_on_vertical_walls(fitted):
    """A flat-ended cylinder has 80+ deg walls that no ball press showed at that position:
    measured MAE 0.32 (0.42 after deformation) with the shipped table."""
    table = fitted[0]
    rr, cc = np.mgrid[:SENSOR.rows, :SENSOR.cols]
    h = np.where(np.hypot(rr - 120, cc - 160) < 40, 1e-3, 0.0).astype(np.float32)
    for g in (h, deform_gel(h, 1e-3, DeformationConfig())):
        ref = render_physical(g, SENSOR, MODEL, None).astype(float)
        sim = render_tactile(g, table, SENSOR, OpticsConfig(noise_std=0.0), None)
        assert np.abs(sim - ref)[g > 0].mean() < 1.0


def test_synthetic_calibration_is_deterministic():
    first, _ = synthetic_calibration(SENSOR, n_images=12, seed=4)
    again, _ = synthetic_calibration(SENSOR, n_images=12, seed=4)
    np.testing.assert_array_equal(again.coeffs, first.coeffs)
    np.testing.assert_array_equal(again.background, first.background)
    other, _ = synthetic_calibration(SENSOR, n_images=12, seed=5)
    assert np.abs(other.coeffs - first.coeffs).max() > 0


def test_fit_with_known_circles_matches_detected(fitted):
    rng = np.random.default_rng(0)
    presses = random_presses(SENSOR, 40, rng)
    bg = _background(rng)
    imgs = [render_physical(ball_press_height(SENSOR, (cx, cy), R, d), SENSOR, MODEL, rng)
            for cx, cy, d in presses]
    circles = [(cx, cy, np.sqrt(2 * R * d - d * d) / SENSOR.pixel_size) for cx, cy, d in presses]
    known = fit_calibration(imgs, bg, R, SENSOR, circles=circles)
    mae_known = _heldout_mae(known, 4, seed=5)[0]
    mae_found = _heldout_mae(fitted[0], 4, seed=5)[0]
    assert mae_found < mae_known + 0.3


def test_make_default_calibration_writes_table_and_readme(tmp_path):
    assert make_default_main(["--sensor", "digit", "--out", str(tmp_path),
                              "--n-images", "12"]) == 0
    table = load_calibration(tmp_path / "digit.npz", get_sensor("digit"))
    assert table.meta["n_images"] == 12 and table.meta["heldout_mae"] < 2.0
    readme = (tmp_path / "README.md").read_text()
    assert "digit.npz" in readme and "vignetting" in readme
    assert (tmp_path / "digit.npz").stat().st_size < 2e6


def test_random_presses_of_a_small_ball_stop_at_its_equator():
    presses = random_presses(SENSOR, 50, np.random.default_rng(0), radius_m=1.2e-3)
    assert max(d for *_, d in presses) <= 1.2e-3
    same = random_presses(SENSOR, 5, np.random.default_rng(0))
    again = random_presses(SENSOR, 5, np.random.default_rng(0), depth_range=(0.5e-3, 2e-3))
    assert same == again  # a 2 mm ball keeps the 0.5-2 mm range exactly
