"""Ball presses as a dataset: exact caps, the split stored per press, circles found again."""

import numpy as np
import pytest

from tactbench.cli import main
from tactbench.dataset import open_dataset, press_objects
from tactbench.dataset.presses import synthetic_press_set, write_press_dataset
from tactbench.sensor.calibrate import random_presses
from tactbench.sensor.calibration import load_calibration
from tactbench.sensor.fit_report import Ball
from tactbench.sensor.physical import PhysicalGelModel, ball_press_height, render_physical
from tactbench.sensor.presets import get_sensor
from tactbench.sensor.press_sets import PressSet, split_presses

SENSOR = get_sensor("gelsight-mini")


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    presses, gels = synthetic_press_set(SENSOR, load_calibration("default", SENSOR), 8, seed=3)
    out = tmp_path_factory.mktemp("presses") / "presses.h5"
    split = write_press_dataset(out, presses, Ball(2e-3, SENSOR), 0.25, 0, gels)
    return out, split, presses


def test_synthetic_presses_are_exact_caps(written):
    out, split, _ = written
    with open_dataset(out) as ds:
        assert press_objects(ds, "train") == ["presses-train"]
        t = ds.read("presses-train").touches
    assert t.no_contact.shape == (240, 320, 3) and len(t) == 6 == len(split["train"])
    assert np.allclose(t.height.reshape(6, -1).max(1), t.press_depth, rtol=1e-3)
    inside = t.depth > 0
    # the camera sees the cap in front of the gel plane, at most press depth deep
    assert (t.depth[inside] <= 0.02).all() and (t.depth[inside] >= 0.02 - 2.001e-3).all()
    assert abs(int(inside.sum()) - int(t.mask.sum())) < 0.1 * t.mask.sum()
    assert np.allclose(np.linalg.norm(t.normal[inside], axis=-1), 1.0, atol=1e-5)
    assert (t.normal[inside][:, 2] < 0).all()  # outward normals face the camera


def test_split_is_stored_per_press(written):
    out, split, presses = written
    train, held = split_presses(8, 0.25, 0)
    assert split["heldout"] == [presses.names[i] for i in held]
    with open_dataset(out) as ds:
        objects = ds.attrs["presses"]["objects"]
        assert objects["presses-heldout"]["split"] == "heldout"
        assert objects["presses-heldout"]["names"] == split["heldout"]
        assert press_objects(ds, "heldout") == ["presses-heldout"]
        rec = ds.read("presses-heldout")
    np.testing.assert_array_equal(rec.touches.rgb, presses.images[held])


def test_found_circles_give_the_true_masks(tmp_path):
    """Images of the physical three-light model stand in for a real sensor's presses."""
    rng = np.random.default_rng(5)
    truth = random_presses(SENSOR, 6, rng, 2e-3)
    model = PhysicalGelModel()
    background = render_physical(np.zeros((240, 320)), SENSOR, model, rng)
    images = np.stack([render_physical(ball_press_height(SENSOR, (cx, cy), 2e-3, d), SENSOR,
                                       model, rng) for cx, cy, d in truth])
    from tactbench.sensor.circles import find_contact_circle

    circles = np.array([find_contact_circle(i, background) for i in images])
    presses = PressSet(images, background, circles, tuple(f"p{k}" for k in range(6)), "test")
    write_press_dataset(tmp_path / "p.h5", presses, Ball(2e-3, SENSOR), 0.0, 0)
    with open_dataset(tmp_path / "p.h5") as ds:
        found = ds.read("presses-train").touches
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
        assert len(ds.read("presses-train").touches) == 4
        assert len(ds.read("presses-heldout").touches) == 1
    capsys.readouterr()
    assert main(["calibrate", "--synthetic", "5", "--presses-out", str(out)]) == 2
    assert "exists; use a new --presses-out" in capsys.readouterr().err
