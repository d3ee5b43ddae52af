"""Press sets: image files, CSV lists and Taxim's dataPack, checked against the sensor."""

import cv2
import numpy as np
import pytest

from tactbench.errors import TactbenchError
from tactbench.sensor.calibrate import fit_calibration, random_presses
from tactbench.sensor.optics import OpticsConfig, render_tactile
from tactbench.sensor.physical import PhysicalGelModel, ball_press_height, render_physical
from tactbench.sensor.presets import get_sensor
from tactbench.sensor.press_sets import (
    read_csv_presses,
    read_datapack,
    read_image_presses,
    read_press_set,
    split_presses,
)

SENSOR = get_sensor("gelsight-mini")
MODEL = PhysicalGelModel()
R = 2e-3


def _write_presses(tmp_path, n=30, seed=2):
    rng = np.random.default_rng(seed)
    bg = render_physical(np.zeros((SENSOR.rows, SENSOR.cols)), SENSOR, MODEL, rng)
    paths, truth = [], []
    for k, (cx, cy, d) in enumerate(random_presses(SENSOR, n, rng)):
        img = render_physical(ball_press_height(SENSOR, (cx, cy), R, d), SENSOR, MODEL, rng)
        paths.append(tmp_path / f"press_{k}.png")
        cv2.imwrite(str(paths[-1]), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        truth.append((cx, cy, np.sqrt(2 * R * d - d * d) / SENSOR.pixel_size))
    cv2.imwrite(str(tmp_path / "bg.png"), cv2.cvtColor(bg, cv2.COLOR_RGB2BGR))
    return paths, tmp_path / "bg.png", bg, np.array(truth)


def test_image_presses_are_rgb_and_fit(tmp_path):
    paths, bg_path, bg, truth = _write_presses(tmp_path)
    presses = read_image_presses(paths, bg_path, SENSOR, R)
    assert presses.names[0] == "press_0.png" and len(presses) == 30
    np.testing.assert_array_equal(presses.background, bg)  # RGB, not BGR
    assert np.abs(presses.circles[:, :2] - truth[:, :2]).max() < 0.5
    table = fit_calibration(list(presses.images), presses.background, R, SENSOR,
                            circles=[tuple(c) for c in presses.circles])
    # Round trip: a held-out press of the physical model against the fitted lookup.
    h = ball_press_height(SENSOR, (150.3, 110.8), R, 1e-3)
    ref = render_physical(h, SENSOR, MODEL, None).astype(float)
    sim = render_tactile(h, table, SENSOR, OpticsConfig(noise_std=0.0), None)
    assert np.abs(sim[h > 0] - ref[h > 0]).mean() < 1.2


def test_bad_press_sets_get_one_line(tmp_path):
    paths, bg_path, bg, _ = _write_presses(tmp_path, n=4)
    (tmp_path / "broken.png").write_bytes(b"not an image")
    with pytest.raises(TactbenchError, match="cannot read image"):
        read_image_presses([tmp_path / "broken.png"], bg_path, SENSOR, R)
    cv2.imwrite(str(tmp_path / "small.png"), np.zeros((100, 100, 3), np.uint8))
    with pytest.raises(TactbenchError, match="small.png is 100x100 px but sensor gelsight-mini"):
        read_image_presses([tmp_path / "small.png"], bg_path, SENSOR, R)
    with pytest.raises(TactbenchError, match="background .* is 100x100 px"):
        read_image_presses(paths, tmp_path / "small.png", SENSOR, R)
    with pytest.raises(TactbenchError, match="sensor digit"):
        read_image_presses(paths, bg_path, get_sensor("digit"), R)
    cv2.imwrite(str(tmp_path / "blank.png"), cv2.cvtColor(bg, cv2.COLOR_RGB2BGR))
    with pytest.raises(TactbenchError, match="blank.png: no contact blob"):
        read_image_presses(paths[:3] + [tmp_path / "blank.png"], bg_path, SENSOR, R)
    with pytest.raises(TactbenchError, match="wider than a ball of 1 mm"):
        read_image_presses(paths, bg_path, SENSOR, 1e-3)
    with pytest.raises(TactbenchError, match="give ball-press IMAGES"):
        read_press_set(SENSOR, R)
    with pytest.raises(TactbenchError, match="a .csv"):
        read_press_set(SENSOR, R, presses=tmp_path / "x.txt")


def test_csv_press_list(tmp_path):
    paths, bg_path, _, truth = _write_presses(tmp_path, n=3)
    rows = ["image,cx,cy,r_px"] + [f"{p.name},{c[0]},{c[1]},{c[2]}" for p, c in
                                   zip(paths, truth, strict=True)]
    (tmp_path / "presses.csv").write_text("\n".join(rows) + "\n")
    presses = read_press_set(SENSOR, R, presses=tmp_path / "presses.csv", background=bg_path)
    np.testing.assert_allclose(presses.circles, truth)
    with pytest.raises(TactbenchError, match="needs --background"):
        read_csv_presses(tmp_path / "presses.csv", None, SENSOR, R)
    (tmp_path / "bad.csv").write_text("image,x\nfoo.png,1\n")
    with pytest.raises(TactbenchError, match="needs a header image,cx,cy,r_px"):
        read_csv_presses(tmp_path / "bad.csv", bg_path, SENSOR, R)
    (tmp_path / "nan.csv").write_text(f"image,cx,cy,r_px\n{paths[0].name},1,2,zz\n")
    with pytest.raises(TactbenchError, match="must be numbers"):
        read_csv_presses(tmp_path / "nan.csv", bg_path, SENSOR, R)


def test_datapack_is_read_in_rgb_order(tmp_path):
    rng = np.random.default_rng(0)
    imgs = rng.integers(0, 255, (3, SENSOR.rows, SENSOR.cols, 3), dtype=np.uint8)
    f0 = rng.integers(0, 255, (SENSOR.rows, SENSOR.cols, 3), dtype=np.uint8)
    np.savez(tmp_path / "dataPack.npz", imgs=imgs, f0=f0,
             touch_center=np.array([[100, 120], [150, 90], [200, 100]]),
             touch_radius=np.array([20, 25, 30]))
    presses = read_datapack(tmp_path / "dataPack.npz", SENSOR, R)
    np.testing.assert_array_equal(presses.images, imgs[..., ::-1])
    np.testing.assert_array_equal(presses.background, f0[..., ::-1])
    np.testing.assert_array_equal(presses.circles[1], [150, 90, 25])  # (x = column, y = row)
    assert presses.names == ("press-000", "press-001", "press-002")
    np.savez(tmp_path / "other.npz", imgs=imgs)
    with pytest.raises(TactbenchError, match="lacks f0, touch_center, touch_radius"):
        read_datapack(tmp_path / "other.npz", SENSOR, R)
    with pytest.raises(TactbenchError, match="is 640x480 px but sensor gelsight-mini"):
        np.savez(tmp_path / "big.npz", imgs=np.zeros((1, 480, 640, 3), np.uint8),
                 f0=np.zeros((480, 640, 3), np.uint8), touch_center=np.zeros((1, 2)),
                 touch_radius=np.ones(1))
        read_datapack(tmp_path / "big.npz", SENSOR, R)


def test_split_is_seeded_and_disjoint():
    train, held = split_presses(48, 0.2, 0)
    assert len(held) == 10 and len(train) == 38 and not set(train) & set(held)
    again, held_again = split_presses(48, 0.2, 0)
    np.testing.assert_array_equal(held, held_again)
    assert not np.array_equal(split_presses(48, 0.2, 1)[1], held)
    assert len(split_presses(10, 0.0, 0)[1]) == 0
    with pytest.raises(TactbenchError, match="must be in"):
        split_presses(10, 1.0, 0)
    with pytest.raises(TactbenchError, match="leave 2 to fit"):
        split_presses(3, 0.2, 0)
