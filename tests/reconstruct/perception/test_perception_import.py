"""`tactbench import-record --perception`: a record with images but no depth is perceived."""

import cv2
import numpy as np

from tactbench.cli import main
from tactbench.dataset import open_dataset
from tactbench.dataset.ta_record import export_record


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
