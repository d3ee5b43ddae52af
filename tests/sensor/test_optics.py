"""Lookup optics: binning formula, reference agreement, background, noise, shadows."""

import numpy as np
import pytest

from tactbench.errors import TactbenchError
from tactbench.sensor.calibration import CalibrationTable
from tactbench.sensor.optics import (
    OpticsConfig,
    angle_bins,
    gaussian_noise,
    intensity_change,
    render_tactile,
)
from tactbench.sensor.physical import ball_press_height
from tactbench.sensor.presets import SensorSpec, get_sensor

SENSOR = SensorSpec("test", rows=48, cols=64, pixel_size=1e-4)


def _random_table(sensor=SENSOR, bins=31, seed=0) -> CalibrationTable:
    rng = np.random.default_rng(seed)
    coeffs = rng.normal(size=(bins, bins, 3, 6)) * [1e-3, 1e-3, 1e-3, 0.05, 0.05, 10.0]
    background = rng.uniform(60, 190, (sensor.rows, sensor.cols, 3))
    return CalibrationTable(bins, coeffs, sensor.rows, sensor.cols, background, sensor.name, {})


def _index_table(bins, sensor=SENSOR) -> CalibrationTable:
    """Constant term R = i, G = j: the rendered change reads back the bin of every pixel."""
    coeffs = np.zeros((bins, bins, 3, 6))
    coeffs[..., 0, 5] = np.arange(bins)[:, None]
    coeffs[..., 1, 5] = np.arange(bins)[None, :]
    coeffs[..., 2, 5] = 1.0
    background = np.zeros((sensor.rows, sensor.cols, 3))
    return CalibrationTable(bins, coeffs, sensor.rows, sensor.cols, background, sensor.name, {})


def _taxim_reference(h_px: np.ndarray, table: CalibrationTable) -> np.ndarray:
    """Straightforward float64 transcription of Taxim's lookup (every pixel, then flat = 0)."""
    h, w = h_px.shape
    dzdrow = (h_px[2:, 1:-1] - h_px[:-2, 1:-1]) / 2.0
    dzdcol = (h_px[1:-1, 2:] - h_px[1:-1, :-2]) / 2.0
    mag = np.pad(np.arctan(np.hypot(dzdrow, dzdcol)), 1, mode="symmetric")
    direction = np.pad(np.arctan2(dzdrow, dzdcol), 1, mode="symmetric")
    i = np.clip(np.floor(mag / (0.5 * np.pi / (table.bins - 1))).astype(int), 0, table.bins - 1)
    j = np.clip(np.floor((direction + np.pi) / (2 * np.pi / (table.bins - 1))).astype(int), 0,
                table.bins - 1)
    yy, xx = np.mgrid[:h, :w].astype(np.float64)
    basis = np.stack([xx * xx, yy * yy, xx * yy, xx, yy, np.ones_like(xx)], axis=-1)
    out = np.einsum("hwck,hwk->hwc", table.coeffs[i, j].astype(np.float64), basis)
    out[mag == 0] = 0.0
    return out


@pytest.mark.parametrize("a,b", [(0.3, 0.0), (-0.3, 0.0), (0.0, 0.7), (0.0, -0.7),
                                 (0.41, -1.3), (-2.2, 0.9), (0.013, 0.004), (5.0, 3.0)])
def test_binning_matches_the_formula_on_planes(a, b):
    """A plane h = a * col + b * row (pixels) has dz/dcol = a, dz/drow = b everywhere."""
    bins = 125
    table = _index_table(bins)
    rr, cc = np.mgrid[:SENSOR.rows, :SENSOR.cols]
    h_px = 50.0 + a * cc + b * rr
    change = intensity_change(h_px * SENSOR.pixel_size, table, SENSOR)
    mag = np.arctan(np.hypot(a, b))
    direction = np.arctan2(b, a)  # Taxim: atan2(row difference, column difference)
    i = int(np.floor(mag / (0.5 * np.pi / (bins - 1))))
    j = int(np.floor((direction + np.pi) / (2 * np.pi / (bins - 1))))
    np.testing.assert_allclose(change[..., 0], i, atol=1e-4)
    np.testing.assert_allclose(change[..., 1], j, atol=1e-4)
    ai, aj = angle_bins(np.array([mag]), np.array([direction]), bins)
    assert (ai[0], aj[0]) == (i, j)


def test_binning_on_a_hand_computed_bump():
    bins = 31
    h_px = np.zeros((SENSOR.rows, SENSOR.cols))
    h_px[20, 30] = 2.0  # one raised pixel: its 4 neighbours see slope 1 pointing at it
    change = intensity_change(h_px * SENSOR.pixel_size, _index_table(bins), SENSOR)
    i_expected = int(np.floor(np.arctan(1.0) / (0.5 * np.pi / (bins - 1))))
    # (row, col) of neighbour -> (dz/drow, dz/dcol) there
    for (r, c), (gr, gc) in {(19, 30): (1.0, 0.0), (21, 30): (-1.0, 0.0),
                             (20, 29): (0.0, 1.0), (20, 31): (0.0, -1.0)}.items():
        j_expected = int(np.floor((np.arctan2(gr, gc) + np.pi) / (2 * np.pi / (bins - 1))))
        assert change[r, c, 0] == pytest.approx(i_expected)
        assert change[r, c, 1] == pytest.approx(min(j_expected, bins - 1))
    # The raised pixel itself and everything else is flat: no change.
    flat = np.ones(h_px.shape, bool)
    flat[[19, 21, 20, 20], [30, 30, 29, 31]] = False
    assert np.abs(change[flat]).max() == 0.0


@pytest.mark.parametrize("case", ["small", "border", "full"])
def test_lookup_matches_reference_implementation(case):
    table = _random_table()
    rr, cc = np.mgrid[:SENSOR.rows, :SENSOR.cols]
    if case == "small":  # sparse path, crop inside the image
        h_px = 8.0 * np.exp(-((rr - 25) ** 2 + (cc - 30) ** 2) / 20.0)
        h_px[h_px < 0.05] = 0.0
    elif case == "border":  # crop touching the image border
        h_px = np.maximum(0.0, 10.0 - 0.4 * np.hypot(rr - 2, cc - 60))
    else:  # dense path, every pixel
        h_px = 3.0 + np.sin(rr / 5.0) * 2.0 + 0.1 * cc
    ref = _taxim_reference(h_px, table)
    got = intensity_change((h_px * SENSOR.pixel_size).astype(np.float32), table, SENSOR)
    close = np.isclose(got, ref, rtol=1e-4, atol=2e-3).all(axis=-1)
    # float32 vs float64 may flip a bin exactly on a boundary; nothing else may differ.
    assert close.mean() > 0.995


def test_zero_height_gives_background():
    table = _random_table()
    h = np.zeros((SENSOR.rows, SENSOR.cols), np.float32)
    img = render_tactile(h, table, SENSOR, OpticsConfig(), None)
    np.testing.assert_array_equal(img, np.rint(table.background).astype(np.uint8))
    noisy = render_tactile(h, table, SENSOR, OpticsConfig(noise_std=2.0),
                           np.random.default_rng(0)).astype(float)
    diff = noisy - np.rint(table.background)
    assert abs(diff.mean()) < 0.1
    assert diff.std() == pytest.approx(2.0, rel=0.1)


def test_noise_is_seeded_and_gaussian():
    img_a = gaussian_noise(np.random.default_rng(3), (240, 320, 3), 2.0)
    img_b = gaussian_noise(np.random.default_rng(3), (240, 320, 3), 2.0)
    np.testing.assert_array_equal(img_a, img_b)
    assert img_a.dtype == np.float32
    assert img_a.std() == pytest.approx(2.0, rel=0.01) and abs(img_a.mean()) < 0.02
    # Fourth moment of a Gaussian: 3 sigma^4.
    assert np.mean(img_a.astype(np.float64) ** 4) / 16.0 == pytest.approx(3.0, rel=0.05)
    assert gaussian_noise(np.random.default_rng(3), (5, 3), 1.0).shape == (5, 3)


def test_render_is_deterministic_per_seed():
    sensor = get_sensor("gelsight-mini")
    table = _random_table(sensor)
    h = ball_press_height(sensor, (150.0, 100.0), 2e-3, 1e-3)
    cfg = OpticsConfig()
    a = render_tactile(h, table, sensor, cfg, np.random.default_rng(7))
    b = render_tactile(h, table, sensor, cfg, np.random.default_rng(7))
    c = render_tactile(h, table, sensor, cfg, np.random.default_rng(8))
    np.testing.assert_array_equal(a, b)
    assert (a != c).mean() > 0.5
    assert a.dtype == np.uint8 and a.shape == (240, 320, 3)


def test_flat_slope_and_first_bin_ramp():
    table = _index_table(31)
    rr, cc = np.mgrid[:SENSOR.rows, :SENSOR.cols]
    step = 0.5 * np.pi / 30
    h = np.zeros((SENSOR.rows, SENSOR.cols))
    h[:, 32:] = (cc[:, 32:] - 31) * np.tan(0.25 * step)  # first bin, quarter of its width
    h *= SENSOR.pixel_size
    plain = render_tactile(h, table, SENSOR, OpticsConfig(noise_std=0, ramp_first_bin=False),
                           None).astype(float)
    ramp = intensity_change(h, table, SENSOR, ramp_first_bin=True)
    assert plain[10, 40, 2] == 1.0  # channel B = constant 1 in every bin
    assert ramp[10, 40, 2] == pytest.approx(0.5, abs=1e-3)  # mag / (step / 2) = 0.5
    steep = render_tactile(h, table, SENSOR, OpticsConfig(noise_std=0, flat_slope=1.0), None)
    assert steep.max() == 0


def test_shadows_darken_only_next_to_the_contact():
    sensor = get_sensor("gelsight-mini")
    table = _random_table(sensor)
    h = ball_press_height(sensor, (160.0, 120.0), 2e-3, 1.5e-3)
    base = render_tactile(h, table, sensor, OpticsConfig(noise_std=0), None).astype(int)
    shade = render_tactile(h, table, sensor, OpticsConfig(noise_std=0, shadows=True),
                           None).astype(int)
    assert (shade <= base).all()
    assert (shade < base - 5).any(axis=-1).sum() > 100
    rr, cc = np.mgrid[:240, :320]
    far = np.hypot(rr - 120, cc - 160) > 32 + 45  # contact radius + longest shadow + blur
    np.testing.assert_array_equal(shade[far], base[far])


def test_shape_mismatch_is_a_clear_error():
    table = _random_table()
    with pytest.raises(TactbenchError, match="load the calibration"):
        render_tactile(np.zeros((10, 10), np.float32), table, SENSOR, OpticsConfig(), None)


def test_frames_keep_their_digest():
    """Shipped table, deformed ball presses (centre, on the border, shallow): the sha256 the
    images had before the lookup kernels were restructured (the same bits, any kernel)."""
    import hashlib

    from tactbench.sensor.calibration import load_calibration
    from tactbench.sensor.deformation import DeformationConfig, deform_gel

    sensor = get_sensor("gelsight-mini")
    table = load_calibration("default", sensor)
    frames = []
    presses = [((120.0, 160.0), 4e-3, 1e-3), ((10.0, 300.0), 3e-3, 1.5e-3),
               ((200.0, 40.0), 8e-3, 0.5e-3), ((120.0, 0.0), 2e-3, 0.8e-3)]
    for k, (centre, radius, depth) in enumerate(presses):
        h = deform_gel(ball_press_height(sensor, centre, radius, depth), depth,
                       DeformationConfig())
        frames.append(render_tactile(h, table, sensor, OpticsConfig(), np.random.default_rng(k)))
        frames.append(render_tactile(h, table, sensor, OpticsConfig(noise_std=0.0), None))
    digest = hashlib.sha256(b"".join(f.tobytes() for f in frames)).hexdigest()[:16]
    assert digest == "b56c61d4d3012273"
