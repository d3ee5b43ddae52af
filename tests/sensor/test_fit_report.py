"""The fit report: re-simulated presses recover the simulator's own ball and kernels, and on
Taxim's real GelSight R1.5 presses our table is at least as close as Taxim's own."""

import json

import cv2
import numpy as np
import pytest

from tactbench.cli import main
from tactbench.dataset.presses import synthetic_press_set
from tactbench.sensor.calibration import CalibrationTable, load_calibration
from tactbench.sensor.deformation import KERNEL_SCALE_KEY, DeformationConfig, scale_kernels
from tactbench.sensor.fit_report import (
    Ball,
    calibrate_press_set,
    fit_kernel_scale,
    measure_ball_radius,
    region_errors,
    with_background,
)
from tactbench.sensor.presets import get_sensor
from tactbench.sensor.shadow_table import ShadowTable
from tactbench.sensor.taxim_data import taxim_available, taxim_set

SENSOR = get_sensor("gelsight-mini")
R = 2e-3


@pytest.fixture(scope="module")
def presses():
    """24 presses of a 2 mm ball rendered through kernels half Taxim's size."""
    table = load_calibration("default", SENSOR)
    table = CalibrationTable(table.bins, table.coeffs, table.rows, table.cols,
                             table.background, table.sensor, {KERNEL_SCALE_KEY: 0.5})
    return synthetic_press_set(SENSOR, table, 24, seed=1, radius=R)[0]


def test_ball_depth_inverts_the_contact_radius():
    ball = Ball(R, SENSOR)
    for depth in (0.5e-3, 1e-3, 1.9e-3):
        a_px = np.sqrt(2 * R * depth - depth**2) / SENSOR.pixel_size
        assert ball.depth(a_px) == pytest.approx(depth, rel=1e-9)
    # near a = R one pixel of radius moves the depth by far more than one pixel
    assert ball.depth_per_pixel(31.5) > 5 * SENSOR.pixel_size > ball.depth_per_pixel(10.0)


def test_region_errors():
    img = np.full((240, 320, 3), 100, np.uint8)
    other = img.copy()
    other[120, 160] = 130  # inside a circle of radius 10 at (160, 120)
    e = region_errors(other, img, (160.0, 120.0, 10.0))
    assert e["ring"] == 0 and e["contact"] == pytest.approx(30 / (np.pi * 100), rel=0.05)
    assert e["image"] == pytest.approx(30 / (240 * 320))


def test_the_simulators_own_ball_and_kernels_are_recovered(presses):
    nominal = Ball(2.5e-3, SENSOR)
    radius, errors = measure_ball_radius(presses, nominal, bins=120, factors=(0.8, 1.0))
    assert radius == pytest.approx(R) and errors[round(R, 7)] < errors[2.5e-3]
    scale, by_scale, _ = fit_kernel_scale(presses, Ball(R, SENSOR), 120, scales=(0.5, 1.0))
    assert scale == 0.5 and by_scale[0.5] < by_scale[1.0]


def test_heldout_presses_of_the_simulator(presses):
    ball = Ball(R, SENSOR)
    wrong = load_calibration("default", get_sensor("digit"))  # another sensor's lookup
    wrong = CalibrationTable(wrong.bins, wrong.coeffs[::-1], 240, 320, wrong.background[:240,
                             :240].repeat(2, 1)[:, :320], "x", {})
    dark = ShadowTable(np.full((3, 63, 9, 10), -30.0, np.float32), np.arange(63) * 0.1)
    table, report = calibrate_press_set(presses, ball, holdout=0.25, seed=0, bins=120,
                                        taxim=wrong, shadows=dark)
    # the simulator's presses have no shadows: a shadow table is offered and refused
    assert report["shadows"]["kept"] is False and table.shadows is None
    assert report["shadows"]["train_error"]["with"] > report["shadows"]["train_error"]["without"]
    assert report["ours_no_shadows"]["contact"] == report["ours"]["contact"]
    assert len(report["heldout"]) == 6 and not set(report["heldout"]) & set(report["train"])
    assert report["kernel_scale"] == 0.5 and table.meta[KERNEL_SCALE_KEY] == 0.5
    # measured: contact 2.13, ring 1.3 grey levels: noise-free renders of presses with 2 grey
    # levels of camera noise (mean |noise| 1.6)
    assert report["ours"]["contact"] < 2.5 and report["ours"]["ring"] < 2.0
    assert report["taxim"]["contact"] > 3 * report["ours"]["contact"]
    assert table.meta["heldout_contact"] == report["ours"]["contact"]


def test_calibrate_cli_on_a_datapack(tmp_path, presses, capsys):
    pack = tmp_path / "dataPack.npz"
    np.savez(pack, imgs=presses.images[..., ::-1], f0=presses.background[..., ::-1],
             touch_center=presses.circles[:, :2], touch_radius=presses.circles[:, 2])
    default = load_calibration("default", SENSOR)
    assert main(["calibrate", "--presses", str(pack), "--bins", "120", "--compare-taxim",
                 "default", "--report", str(tmp_path / "r.json"), "--out",
                 str(tmp_path / "t.npz"), "--presses-out", str(tmp_path / "p.h5")]) == 0
    out = capsys.readouterr().out
    assert "| ours |" in out and "| taxim |" in out
    report = json.loads((tmp_path / "r.json").read_text())
    assert set(report["ours"]) >= {"contact", "ring", "image", "per_press"}
    assert len(report["heldout"]) == 5 and report["kernel_scale"] == 0.5
    figure = cv2.imread(str(tmp_path / "t.png"))
    assert figure is not None and figure.shape[0] > 400  # four rows of presses
    assert load_calibration(tmp_path / "t.npz", SENSOR).meta["n_heldout"] == 5
    assert default.bins == 120
    for flag, value, fragment in (("--bins", "5000", "outside 16-250"),
                                  ("--holdout", "1.5", "must be in [0, 1)")):
        assert main(["calibrate", "--presses", str(pack), flag, value, "--out",
                     str(tmp_path / "x.npz")]) == 2
        assert fragment in capsys.readouterr().err


@pytest.mark.skipif(not taxim_available(), reason="needs the taxim wheel ('tactbench[real]')")
def test_real_r15_presses_ours_at_least_as_close_as_taxims():
    """Taxim's 48 real GelSight R1.5 presses, a seeded fifth held out (Taxim's own table was
    fitted on all of them). Measured: contact 3.09 vs 3.14, ring 4.50 vs 5.15 grey levels."""
    from tactbench.sensor.press_sets import read_datapack

    sensor = get_sensor("gelsight-r1.5")
    folder = taxim_set("gelsight")
    presses = read_datapack(folder / "dataPack.npz", sensor, R)
    taxim = load_calibration(folder / "polycalib.npz", sensor)
    _, report = calibrate_press_set(presses, Ball(1.8e-3, sensor), taxim=taxim)
    assert report["ours"]["contact"] <= report["taxim"]["contact"]
    assert report["ours"]["ring"] <= report["taxim"]["ring"]
    shipped = load_calibration("default", sensor)
    assert shipped.meta["source"] == "real" and "MIT" in shipped.meta["licence"]
    deformation = scale_kernels(DeformationConfig(), report["kernel_scale"])
    assert deformation.kernel_sizes[0] < DeformationConfig().kernel_sizes[0]
    assert with_background(taxim, shipped).shadows is shipped.shadows
