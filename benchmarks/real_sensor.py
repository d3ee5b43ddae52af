"""The simulator and the perception against real GelSight presses (Taxim's sets, taxim wheel).

    pip install -e '.[real]'
    python benchmarks/real_sensor.py [--sets r1.5,mini] [--unet PATH] [--json FILE]

Per set: a seeded fifth of the presses is held out (``split_presses``, seed 0), the ball radius
and the deformation's kernel scale are chosen on the rest, and each held-out press is simulated
with our table and with Taxim's own ``polycalib.npz`` (which was fitted on every press, the
held-out ones included): mean absolute grey error inside the contact, in the ring to twice its
radius and over the image. Then the presses become a press dataset, ``mlp-poisson`` is fitted
on its training presses and scored on the held-out ones (ball-cap depth RMSE inside 0.85 of the
contact radius, peak-depth error, median normal error, ms per image), with ``--unet PATH``
beside it (a U-Net trained on simulated touches rendered with this set's real table).
"""

from __future__ import annotations

from tactbench.executor import pin_cpu_paths

pin_cpu_paths()  # before numpy and torch are imported, as the CLI does

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np
import torch

from reconstruct.perception.evaluate import press_scores
from reconstruct.perception.train_mlp import train_mlp_poisson
from tactbench.dataset import open_dataset, press_objects
from tactbench.dataset.presses import write_press_dataset
from tactbench.sensor.calibration import load_calibration
from tactbench.sensor.deformation import DeformationConfig, calibrated_deformation
from tactbench.sensor.fit_report import Ball, calibrate_press_set, format_report, press_gels
from tactbench.sensor.presets import SensorSpec, get_sensor
from tactbench.sensor.press_sets import read_datapack
from tactbench.sensor.taxim_data import taxim_set

# name -> (Taxim set, sensor): the Mini set is 640x480 at Taxim's pixel size, not our preset.
SETS = {
    "r1.5": ("gelsight", get_sensor("gelsight-r1.5")),
    "mini": ("gelsight_mini", SensorSpec("gelsight-mini-640", 480, 640, 29.5e-6)),
}


def perception_rows(data: Path, names: list[str]) -> dict[str, dict]:
    """press_scores of each perception on the held-out presses of ``data``."""
    rows = {}
    with open_dataset(data) as ds:
        oid = press_objects(ds, "heldout")[0]
        touches = ds.read(oid).touches
        circles = ds.attrs["presses"]["objects"][oid]["circles"]
        for name in names:
            s = press_scores(name, touches, ds.sensor, circles)
            rows[name] = {"depth_rmse_mm": float(np.mean(s["depth_rmse_mm"])),
                          "peak_rel_err": float(np.mean(s["peak_rel_err"])),
                          "normal_median_deg": float(np.nanmedian(s["normal_deg"])),
                          "ms_per_image": float(s["ms_per_image"])}
    return rows


def run_set(name: str, unet: str | None, work: Path) -> dict:
    set_name, sensor = SETS[name]
    folder = taxim_set(set_name)
    presses = read_datapack(folder / "dataPack.npz", sensor, 2e-3)
    taxim = load_calibration(folder / "polycalib.npz", sensor)
    table, report = calibrate_press_set(presses, Ball(2e-3, sensor), taxim=taxim,
                                        measure_radius=True)
    ball = Ball(report["ball_radius"], sensor)
    a = np.median(presses.circles[:, 2])
    equator = int((presses.circles[:, 2] * sensor.pixel_size >= ball.radius).sum())
    per_pixel = ball.depth_per_pixel(a)
    print(f"\n## {name}: {len(presses)} presses, ball radius {ball.radius * 1e3:.3g} mm "
          f"(cross-validated error by radius: {report['ball_radius_cv_error']}), kernel scale "
          f"{report['kernel_scale']}; median contact radius {a:.0f} px, where one pixel of "
          "radius moves the depth by "
          + (f"{per_pixel * 1e3:.3f} mm" if np.isfinite(per_pixel) else "an unbounded amount")
          + f"; {equator} presses at or past the ball's equator\n")
    print(format_report(report))
    data = work / f"{name}-presses.h5"
    deformation = calibrated_deformation(DeformationConfig(), table.meta)
    write_press_dataset(data, presses, ball, report["holdout"], report["seed"],
                        press_gels(presses, ball, deformation))
    weights = work / f"{name}-mlp.pt"
    train_mlp_poisson([data], weights)
    names = [f"mlp-poisson:{weights}"] + ([f"unet:{unet}"] if unet else [])
    rows = perception_rows(data, names)
    print("\n| perception | depth RMSE (mm) | peak-depth error | median normal error (deg) "
          "| ms/image |\n|---|---|---|---|---|")
    for n, r in rows.items():
        print(f"| {n.split(':')[0]} | {r['depth_rmse_mm']:.3f} | "
              f"{100 * r['peak_rel_err']:.1f} % | {r['normal_median_deg']:.2f} | "
              f"{r['ms_per_image']:.0f} |")
    return {"calibration": {k: v for k, v in report.items()
                            if k in ("ours", "taxim", "heldout", "ball_radius", "kernel_scale",
                                     "ball_radius_cv_error")},
            "perception": {n.split(":")[0]: r for n, r in rows.items()}}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sets", default="r1.5,mini", help=f"comma list of {', '.join(SETS)}")
    p.add_argument("--unet", default=None, help="U-Net weights of gelsight-r1.5 to score too")
    p.add_argument("--json", default=None, help="write the figures as JSON")
    args = p.parse_args()
    torch.set_num_threads(1)
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.sets.split(","):
            out[name] = run_set(name, args.unet if name == "r1.5" else None, Path(tmp))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
