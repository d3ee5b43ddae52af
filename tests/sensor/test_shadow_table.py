"""Taxim's measured shadow table: cast outward from the contact boundary, stored with a table."""

from dataclasses import replace

import numpy as np
import pytest

from tactbench.sensor.calibration import load_calibration, save_calibration
from tactbench.sensor.optics import OpticsConfig, render_tactile
from tactbench.sensor.physical import ball_press_height
from tactbench.sensor.presets import get_sensor
from tactbench.sensor.shadow_table import ShadowTable, load_shadow_table, shadowed_change
from tactbench.sensor.taxim_data import taxim_available, taxim_set

SENSOR = get_sensor("gelsight-mini")


def _table(value=-20.0, steps=10):
    values = np.full((3, 63, 9, steps), value, np.float32)
    values[1] = np.inf  # no green shadows
    return ShadowTable(values, np.arange(63) * 0.1)


def _press():
    h = ball_press_height(SENSOR, (160.0, 120.0), 2e-3, 1e-3)
    return h / SENSOR.pixel_size, h > 0.4e-3


def test_shadows_fall_outside_the_contact_and_darken_only():
    gel_px, contact = _press()
    change = np.zeros((240, 320, 3), np.float32)
    out = shadowed_change(change, gel_px, contact, _table(), SENSOR.pixel_size)
    yy, xx = np.mgrid[0:240, 0:320]
    r = np.hypot(xx - 160, yy - 120)
    a = np.sqrt(2 * 2e-3 * 1e-3 - 1e-6) / SENSOR.pixel_size  # contact radius, px
    assert (out <= 1e-6).all() and out[..., 1].min() == 0  # darkens; green has no shadow
    ring = (r > 0.9 * a) & (r < 0.9 * a + 8)
    assert out[..., 0][ring].mean() < -5 and out[..., 0][r > a + 40].min() > -0.01
    assert out[..., 0][r < 0.3 * a].min() > -0.01  # none cast into the contact


def test_a_table_carries_its_shadows_through_save_and_render(tmp_path):
    table = replace(load_calibration("default", SENSOR), shadows=_table())
    path = save_calibration(table, tmp_path / "t.npz")
    back = load_calibration(path, SENSOR)
    np.testing.assert_array_equal(back.shadows.values, table.shadows.values)
    gel_px, contact = _press()
    gel = (gel_px * SENSOR.pixel_size).astype(np.float32)
    plain = render_tactile(gel, replace(table, shadows=None), SENSOR,
                           OpticsConfig(noise_std=0.0), None).astype(int)
    shaded = render_tactile(gel, back, SENSOR, OpticsConfig(noise_std=0.0), None,
                            contact).astype(int)
    assert (shaded[..., 0] - plain[..., 0]).min() < -10
    assert abs(shaded[..., 1] - plain[..., 1]).max() < 25  # only Taxim's final blur
    derived = render_tactile(gel, back, SENSOR, OpticsConfig(noise_std=0.0), None)
    assert np.abs(derived.astype(int) - shaded).mean() < 0.5  # mask from the gel itself


@pytest.mark.skipif(not taxim_available(), reason="needs the taxim wheel ('tactbench[real]')")
def test_taxims_table_reads_in_rgb_order():
    raw = np.load(taxim_set("gelsight") / "shadowTable.npz", allow_pickle=True)["shadowTable"]
    table = load_shadow_table(taxim_set("gelsight") / "shadowTable.npz")
    assert table.values.shape[:3] == (3, 63, 9)
    first = next(idx for idx in np.ndindex(raw.shape[1:]) if len(raw[(2, *idx)]))
    ray = np.asarray(raw[(2, *first)], np.float32)  # BGR: index 2 is red
    np.testing.assert_array_equal(table.values[(0, *first)][:len(ray)], ray)
    assert np.isinf(table.values[(0, *first)][len(ray):]).all()
