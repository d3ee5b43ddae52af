"""A sensor of another size, described by a file: calibrate -> presses -> mlp-poisson ->
perceive, and generate; each command refuses frames of the wrong size with one line."""

import json

import cv2
import numpy as np
import pytest

from tactbench.cli import main
from tactbench.dataset import open_dataset


@pytest.fixture(scope="module")
def own_sensor(tmp_path_factory):
    folder = tmp_path_factory.mktemp("own")
    sensor = folder / "square.json"
    sensor.write_text(json.dumps({"name": "square", "rows": 320, "cols": 320,
                                  "pixel_size": "0.06mm"}))
    table, presses, weights = folder / "square.npz", folder / "p.h5", folder / "w.pt"
    assert main(["calibrate", "--synthetic", "20", "--sensor", str(sensor), "--out",
                 str(table)]) == 0
    assert main(["calibrate", "--synthetic", "12", "--sensor", str(sensor), "--table",
                 str(table), "--presses-out", str(presses)]) == 0
    assert main(["perception", "train", "--kind", "mlp-poisson", "--data", str(presses),
                 "--out", str(weights), "--steps", "600", "--quiet"]) == 0
    return folder, sensor, table, presses, weights


def test_perception_of_an_own_sensor(own_sensor, capsys):
    folder, sensor, _, presses, weights = own_sensor
    capsys.readouterr()
    report = folder / "perc.json"
    assert main(["perception", "eval", "--data", str(presses), "--perception",
                 f"mlp-poisson:{weights}", "--json", str(report)]) == 0
    row = json.loads(report.read_text())["perception"][f"mlp-poisson:{weights}"]
    # measured on the 2 held-out presses: 0.086 mm, peak 4.9 %, 4.3 degrees
    assert row["presses"] == 2 and row["depth_rmse_mm"] < 0.15
    assert row["peak_rel_err"] < 0.15 and row["normal_median_deg"] < 8
    with open_dataset(presses) as ds:
        assert ds.sensor["rows"] == ds.sensor["cols"] == 320
        held = ds.read("presses-heldout").touches
    cv2.imwrite(str(folder / "press.png"), held.rgb[0][..., ::-1])
    cv2.imwrite(str(folder / "frame.png"), held.no_contact[..., ::-1])
    assert main(["perceive", str(folder / "press.png"), "--no-contact", str(folder / "frame.png"),
                 "--sensor", str(sensor), "--perception", f"mlp-poisson:{weights}", "--out",
                 str(folder / "seen")]) == 0
    seen = np.load(folder / "seen" / "press.npz")
    assert seen["height"].shape == (320, 320) and seen["height"].dtype == np.float32
    assert seen["normal"].shape == (320, 320, 3) and seen["mask"].dtype == bool
    assert abs(seen["height"].max() - held.press_depth[0]) < 0.2 * held.press_depth[0]
    iou = (seen["mask"] & held.mask[0]).sum() / (seen["mask"] | held.mask[0]).sum()
    assert iou > 0.7
    assert cv2.imread(str(folder / "seen" / "press.png")).shape == (320, 960, 3)


def test_perceive_refuses_frames_of_another_size(own_sensor, capsys):
    folder, sensor, _, _, weights = own_sensor
    cv2.imwrite(str(folder / "small.png"), np.zeros((240, 320, 3), np.uint8))
    cv2.imwrite(str(folder / "ok.png"), np.zeros((320, 320, 3), np.uint8))
    base = ["perceive", "--sensor", str(sensor), "--perception", f"mlp-poisson:{weights}",
            "--out", str(folder / "x")]
    assert main([*base, str(folder / "small.png"), "--no-contact", str(folder / "ok.png")]) == 2
    assert "small.png is 320x240 px but sensor square is 320x320" in capsys.readouterr().err
    assert main([*base, str(folder / "ok.png"), "--no-contact", str(folder / "small.png")]) == 2
    err = capsys.readouterr().err
    assert "--no-contact" in err and err.count("\n") == 1


def test_generate_with_an_own_sensor(own_sensor, tmp_path):
    _, sensor, table, _, _ = own_sensor
    out = tmp_path / "g.h5"
    assert main(["generate", "--shapes", "bowl", "--per-category", "1", "--touches", "2",
                 "--sensor", str(sensor), "--calibration", str(table), "--out", str(out),
                 "--quiet"]) == 0
    with open_dataset(out) as ds:
        assert ds.sensor["name"] == "square" and ds.sensor["pixel_size"] == pytest.approx(6e-5)
        touches = ds.read(ds.object_ids[0]).touches
    assert touches.rgb.shape == (2, 320, 320, 3) and touches.mask.any()
