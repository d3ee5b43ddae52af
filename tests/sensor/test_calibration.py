"""Calibration tables: own format round trip, Taxim files, resolution change, bad files."""

import pickle
from pathlib import Path

import numpy as np
import pytest

from tactbench.errors import TactbenchError
from tactbench.sensor.calibration import (
    TAXIM_FLAT_BACKGROUND,
    CalibrationTable,
    load_calibration,
    poly_rescale_matrix,
    rescale_table,
    save_calibration,
)
from tactbench.sensor.presets import SENSORS, SensorSpec, get_sensor

TAXIM = Path(__file__).parents[2] / ".." / "shared" / "data" / "taxim"
needs_taxim = pytest.mark.skipif(not (TAXIM / "polycalib.npz").is_file(),
                                 reason="../shared/data/taxim not available")


def _poly(coeffs: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    basis = np.stack([x * x, y * y, x * y, x, y, np.ones_like(x)], axis=-1)
    return (coeffs * basis).sum(-1)


def _random_table(rows=24, cols=32, bins=7, seed=0) -> CalibrationTable:
    rng = np.random.default_rng(seed)
    coeffs = rng.normal(size=(bins, bins, 3, 6)) * [1e-3, 1e-3, 1e-3, 0.1, 0.1, 10.0]
    background = rng.uniform(0, 255, (rows, cols, 3))
    return CalibrationTable(bins, coeffs, rows, cols, background, "test", {"source": "random"})


def test_save_load_round_trip(tmp_path):
    table = _random_table()
    path = save_calibration(table, tmp_path / "t.npz")
    sensor = SensorSpec("test", rows=24, cols=32, pixel_size=1e-4)
    loaded = load_calibration(path, sensor)
    assert loaded.bins == table.bins and loaded.sensor == "test"
    assert loaded.meta == {"source": "random"}
    np.testing.assert_array_equal(loaded.coeffs, table.coeffs)
    # Background is stored as uint8: rounding error at most half a level.
    assert np.abs(loaded.background - table.background).max() <= 0.5 + 1e-4
    assert loaded.coeffs.dtype == np.float32 and not loaded.coeffs.flags.writeable


def test_table_is_immutable_and_pickles():
    table = _random_table()
    assert not table.coeffs.flags.writeable and not table.background.flags.writeable
    with pytest.raises(AttributeError):
        table.bins = 3
    copy = pickle.loads(pickle.dumps(table))
    np.testing.assert_array_equal(copy.coeffs, table.coeffs)
    np.testing.assert_array_equal(copy.background, table.background)
    assert copy.meta == table.meta and copy.rows == table.rows
    assert not copy.coeffs.flags.writeable and not copy.background.flags.writeable


def test_rescale_matrix_is_exact():
    rng = np.random.default_rng(1)
    w = rng.normal(size=6)
    ax, bx, ay, by = 1.7, -0.3, 0.6, 2.5
    x, y = rng.uniform(0, 300, 50), rng.uniform(0, 200, 50)
    direct = _poly(w, ax * x + bx, ay * y + by)
    np.testing.assert_allclose(_poly(poly_rescale_matrix(ax, bx, ay, by) @ w, x, y), direct,
                               rtol=1e-10)


def test_rescale_table_keeps_the_image_function():
    table = _random_table(rows=48, cols=64)
    small = rescale_table(table, 24, 32)
    assert (small.rows, small.cols) == (24, 32) and small.background.shape == (24, 32, 3)
    # Pixel centre (c, r) at 24x32 sits at ((c + .5) * 2 - .5, (r + .5) * 2 - .5) at 48x64.
    c, r = np.meshgrid(np.arange(32.0), np.arange(24.0))
    for i, j in [(0, 0), (3, 5), (6, 6)]:
        for ch in range(3):
            big = _poly(table.coeffs[i, j, ch].astype(np.float64), (c + 0.5) * 2 - 0.5,
                        (r + 0.5) * 2 - 0.5)
            got = _poly(small.coeffs[i, j, ch].astype(np.float64), c, r)
            np.testing.assert_allclose(got, big, rtol=1e-4, atol=1e-3)


@needs_taxim
def test_taxim_file_channel_order():
    raw = np.load(TAXIM / "polycalib.npz")
    sensor = get_sensor("gelsight-r1.5")  # 480 x 640: Taxim's own size, no rescale
    table = load_calibration(TAXIM / "polycalib.npz", sensor)
    assert table.bins == int(raw["bins"]) == 125
    # Taxim's arrays follow OpenCV's BGR order: its "r" is our blue channel.
    np.testing.assert_allclose(table.coeffs[..., 2, :], raw["grad_r"], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(table.coeffs[..., 1, :], raw["grad_g"], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(table.coeffs[..., 0, :], raw["grad_b"], rtol=1e-6, atol=1e-9)
    np.testing.assert_array_equal(table.background, np.broadcast_to(
        np.float32(TAXIM_FLAT_BACKGROUND), (480, 640, 3)))
    assert table.meta["format"] == "taxim"


@needs_taxim
@pytest.mark.parametrize("fname,bins", [("digit_polycalib.npz", 125),
                                        ("gelsight_r1.5_polycalib.npz", 120),
                                        ("polycalib.npz", 125)])
@pytest.mark.parametrize("sensor_name", list(SENSORS))
def test_taxim_files_load_at_every_sensor_size(fname, bins, sensor_name):
    sensor = get_sensor(sensor_name)
    table = load_calibration(TAXIM / fname, sensor)
    assert table.bins == bins
    assert table.coeffs.shape == (bins, bins, 3, 6)
    assert table.background.shape == (sensor.rows, sensor.cols, 3)
    assert np.isfinite(table.coeffs).all()
    # Rescaling preserves the intensity at the image centre (same field of view).
    native = load_calibration(TAXIM / fname, get_sensor("gelsight-r1.5"))
    xc, yc = (sensor.cols - 1) / 2, (sensor.rows - 1) / 2
    np.testing.assert_allclose(
        _poly(table.coeffs[5, 10].astype(np.float64), xc, yc),
        _poly(native.coeffs[5, 10].astype(np.float64), 319.5, 239.5), rtol=1e-3, atol=1e-2)


@pytest.mark.parametrize("sensor_name", list(SENSORS))
def test_shipped_defaults_load(sensor_name):
    sensor = get_sensor(sensor_name)
    table = load_calibration("default", sensor)
    assert table.sensor == sensor_name
    assert (table.rows, table.cols) == (sensor.rows, sensor.cols)
    if sensor_name == "gelsight-r1.5":  # fitted to Taxim's real presses (held-out errors)
        assert table.meta["source"] == "real" and table.meta["n_heldout"] == 10
        # measured: contact 3.09 vs 3.14, ring 4.50 vs 5.15 grey levels
        assert table.meta["heldout_contact"] <= table.meta["taxim_heldout_contact"]
        assert table.meta["heldout_ring"] <= table.meta["taxim_heldout_ring"]
        assert table.shadows is None
    else:
        assert table.meta["source"] == "synthetic"
        assert 0 < table.meta["heldout_mae"] < 1.5


def _one_line_error(path, sensor) -> str:
    with pytest.raises(TactbenchError) as info:
        load_calibration(path, sensor)
    msg = str(info.value)
    assert "\n" not in msg and msg
    return msg


def test_bad_calibration_files(tmp_path):
    sensor = SensorSpec("test", rows=24, cols=32, pixel_size=1e-4)
    assert "does not exist" in _one_line_error(tmp_path / "missing.npz", sensor)
    (tmp_path / "text.npz").write_text("not a zip")
    assert "not a readable npz" in _one_line_error(tmp_path / "text.npz", sensor)
    np.savez(tmp_path / "keys.npz", foo=np.zeros(3))
    assert "has keys ['foo']" in _one_line_error(tmp_path / "keys.npz", sensor)
    np.savez(tmp_path / "taxim_nan.npz", bins=3, grad_r=np.full((3, 3, 6), np.nan),
             grad_g=np.zeros((3, 3, 6)), grad_b=np.zeros((3, 3, 6)))
    assert "NaN" in _one_line_error(tmp_path / "taxim_nan.npz", sensor)
    np.savez(tmp_path / "taxim_shape.npz", bins=3, grad_r=np.zeros((3, 4, 6)),
             grad_g=np.zeros((3, 3, 6)), grad_b=np.zeros((3, 3, 6)))
    assert "expected (3, 3, 6)" in _one_line_error(tmp_path / "taxim_shape.npz", sensor)
    good = save_calibration(_random_table(), tmp_path / "good.npz")
    data = dict(np.load(good))
    data["coeffs"] = data["coeffs"].copy()
    data["coeffs"][0, 0, 0, 0] = np.nan
    np.savez(tmp_path / "own_nan.npz", **data)
    assert "NaN" in _one_line_error(tmp_path / "own_nan.npz", sensor)
    data = dict(np.load(good))
    data["background"] = data["background"][:10]
    np.savez(tmp_path / "own_shape.npz", **data)
    assert "background has shape" in _one_line_error(tmp_path / "own_shape.npz", sensor)
    np.save(tmp_path / "array.npy", np.zeros((4, 4)))  # a bare array (was a traceback)
    assert "one bare array" in _one_line_error(tmp_path / "array.npy", sensor)
    np.savez(tmp_path / "bins.npz", bins=np.str_("many"), grad_r=np.zeros((2, 2, 6)),
             grad_g=np.zeros((2, 2, 6)), grad_b=np.zeros((2, 2, 6)))
    assert "bins 'many'" in _one_line_error(tmp_path / "bins.npz", sensor)  # was a traceback


def test_missing_default_names_the_fix(tmp_path, monkeypatch):
    monkeypatch.setenv("TACTBENCH_ASSETS", str(tmp_path))
    msg = _one_line_error("default", get_sensor("gelsight-mini"))
    assert "make_default_calibration" in msg


def test_table_rejects_bad_shapes():
    with pytest.raises(TactbenchError):
        CalibrationTable(4, np.zeros((4, 4, 3, 5)), 2, 2, np.zeros((2, 2, 3)), "x", {})
    with pytest.raises(TactbenchError):
        CalibrationTable(4, np.zeros((4, 4, 3, 6)), 2, 2, np.zeros((2, 3, 3)), "x", {})
