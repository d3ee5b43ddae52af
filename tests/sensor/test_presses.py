"""Ball presses as a dataset record: exact caps, circles found again from the images."""

import numpy as np
import pytest

from tactbench.cli import main
from tactbench.dataset import open_dataset
from tactbench.sensor.calibrate import random_presses
from tactbench.sensor.calibration import load_calibration
from tactbench.sensor.physical import PhysicalGelModel, ball_press_height, render_physical
from tactbench.sensor.presets import get_sensor
from tactbench.sensor.presses import presses_from_images, synthetic_presses

SENSOR = get_sensor("gelsight-mini")


@pytest.fixture(scope="module")
def presses():
    return synthetic_presses(SENSOR, load_calibration("default", SENSOR), 8, seed=3)


def test_synthetic_presses_are_exact_caps(presses):
    t = presses.touches
    assert t.no_contact.shape == (240, 320, 3) and len(t) == 8
    assert np.allclose(t.height.reshape(8, -1).max(1), t.press_depth, rtol=1e-3)
    inside = t.depth > 0
    # the camera sees the cap in front of the gel plane, at most press depth deep
    assert (t.depth[inside] <= 0.02).all() and (t.depth[inside] >= 0.02 - 2.001e-3).all()
    assert abs(int(inside.sum()) - int(t.mask.sum())) < 0.1 * t.mask.sum()
    assert np.allclose(np.linalg.norm(t.normal[inside], axis=-1), 1.0, atol=1e-5)
    assert (t.normal[inside][:, 2] < 0).all()  # outward normals face the camera


def test_presses_from_images_find_the_presses_again():
    """Images of the physical three-light model stand in for a real sensor's presses."""
    rng = np.random.default_rng(5)
    truth = random_presses(SENSOR, 6, rng, 2e-3)
    model = PhysicalGelModel()
    background = render_physical(np.zeros((240, 320)), SENSOR, model, rng)
    images = [render_physical(ball_press_height(SENSOR, (cx, cy), 2e-3, d), SENSOR, model, rng)
              for cx, cy, d in truth]
    found = presses_from_images(images, background, 2e-3, SENSOR).touches
    depth = np.array([d for *_, d in truth])
    masks = np.stack([ball_press_height(SENSOR, (cx, cy), 2e-3, d) > 1e-5 for cx, cy, d in truth])
    iou = (found.mask & masks).sum((1, 2)) / (found.mask | masks).sum((1, 2))
    # measured: masks IoU 0.967-0.997; press depths within 17 % (R - sqrt(R^2 - a^2) is steep
    # in the circle radius a for deep presses, a near R)
    assert iou.min() > 0.95
    assert np.allclose(found.press_depth, depth, rtol=0.25)
    assert np.array_equal(found.no_contact, background)


def test_calibrate_writes_presses_as_a_dataset(tmp_path, capsys):
    out = tmp_path / "presses.h5"
    assert main(["calibrate", "--synthetic", "5", "--presses-out", str(out)]) == 0
    with open_dataset(out) as ds:
        rec = ds.read("ball-presses")
    assert len(rec.touches) == 5 and rec.touches.no_contact is not None
    capsys.readouterr()
    assert main(["calibrate", "--synthetic", "5", "--presses-out", str(out)]) == 2
    assert "exists; use a new --presses-out" in capsys.readouterr().err
