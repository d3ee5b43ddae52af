"""`tactbench perception` commands: a record with images but no depth is perceived; training
refuses what it cannot do before any work."""

import cv2
import numpy as np

from tactbench.cli import main
from tactbench.dataset import open_dataset
from tactbench.dataset.ta_export import export_record


def test_a_record_without_depth_is_perceived(presses, mlp_weights, tmp_path, capsys):
    with open_dataset(presses[1]) as ds:
        truth = ds.read(ds.object_ids[0]).touches
    folder = tmp_path / "record"
    export_record(presses[1], "ball-presses", folder)
    for pattern in ("*_depth.npy", "*_normal.npy", "*_foreground_mask.png"):
        for f in folder.glob(pattern):
            f.unlink()
    frame = tmp_path / "no_contact.png"
    cv2.imwrite(str(frame), truth.no_contact[..., ::-1])
    out = tmp_path / "imported.h5"
    argv = ["import-record", str(folder), "--out", str(out), "--object", "balls"]
    assert main(argv) == 2  # no depth and no perception
    assert "give --perception unet (with --no-contact)" in capsys.readouterr().err
    assert main([*argv, "--perception", f"mlp-poisson:{mlp_weights}"]) == 2
    assert "pass --no-contact IMAGE" in capsys.readouterr().err
    assert main([*argv, "--perception", f"mlp-poisson:{mlp_weights}", "--no-contact",
                 str(frame)]) == 0
    with open_dataset(out) as ds:
        got = ds.read("balls").touches
    assert np.array_equal(got.no_contact, truth.no_contact)
    assert np.array_equal(got.rgb, truth.rgb)
    both = (got.depth > 0) & (truth.depth > 0)
    iou = both.sum() / ((got.depth > 0) | (truth.depth > 0)).sum()
    assert iou > 0.8  # measured 0.93
    assert np.median(np.abs(got.depth[both] - truth.depth[both])) < 1.5e-4  # measured ~40 um


def test_perception_eval_prints_the_accuracy_table(presses, mlp_weights, capsys):
    argv = ["perception", "eval", "--data", str(presses[1]), "--perception",
            f"mlp-poisson:{mlp_weights}", "--touches", "6"]
    assert main(argv) == 0
    rows = {line.split("|")[1].strip(): line.split("|")[2:-1]
            for line in capsys.readouterr().out.splitlines() if line.startswith("| ")}
    touches, mae, degrees, iou, ms = (float(v) for v in rows["ball"])
    assert touches == 6 and rows["all"] == rows["ball"]
    assert iou > 0.85 and mae < 120 and degrees < 6 and ms > 0  # as test_perception_mlp


def test_show_draws_the_perceived_contact(presses, mlp_weights, tmp_path):
    out = tmp_path / "balls.png"
    argv = ["show", str(presses[1]), "--touches", "3", "--perception",
            f"mlp-poisson:{mlp_weights}", "--out", str(out)]
    assert main(argv) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20000


def test_training_refuses_an_image_size_the_network_cannot_halve(tmp_path, capsys):
    sensor = tmp_path / "odd.json"
    sensor.write_text('{"name": "odd-mini", "rows": 250, "cols": 330, "pixel_size": "0.06mm"}')
    argv = ["perception", "train", "--kind", "unet", "--sensor", str(sensor), "--work",
            str(tmp_path / "work")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "multiples of 16" in err and "250x330" in err and "crop them to 240x320" in err
    assert not any((tmp_path / "work").iterdir())  # refused before any simulation


def test_distillation_needs_a_readable_teacher_before_any_work(tmp_path, capsys):
    base = ["perception", "train", "--kind", "unet", "--work", str(tmp_path / "work")]
    assert main([*base, "--profile", "fast"]) == 2
    assert "--distil-from" in capsys.readouterr().err
    broken = tmp_path / "teacher.pt"
    broken.write_bytes(b"not a weights file")
    assert main([*base, "--profile", "fast", "--distil-from", str(broken)]) == 2
    err = capsys.readouterr().err
    assert "cannot read the teacher U-Net" in err and "Traceback" not in err
    assert not (tmp_path / "work").exists() or not any((tmp_path / "work").iterdir())
