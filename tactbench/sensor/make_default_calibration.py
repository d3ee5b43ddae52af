"""Regenerate the shipped calibration tables ``assets/calibration/<sensor>.npz`` and README.

    python -m tactbench.sensor.make_default_calibration [--sensor gelsight-mini | all]
        [--out DIR] [--n-images 60] [--seed 0] [--bins 120]

A preset with a real press set (``REAL_SETS``: GelSight R1.5, from the taxim wheel) is fitted to
those real presses as ``tactbench calibrate`` fits them (a seeded fifth held out, the ball radius
measured, the deformation's kernel scale fitted) and scored on the held-out presses beside
Taxim's own table. The others are fitted (tactbench.sensor.calibrate.synthetic_calibration) to
ball presses rendered with the physical gel model, then checked on 10 held-out presses (another
seed) against the noise-free physical model. The README in the output folder is rewritten from
the metadata of every table there.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from tactbench.assets import assets_dir
from tactbench.sensor.calibrate import heldout_error, synthetic_calibration
from tactbench.sensor.calibration import CalibrationTable, load_calibration, save_calibration
from tactbench.sensor.physical import PhysicalGelModel
from tactbench.sensor.presets import SENSORS, get_sensor

COMMAND = "python -m tactbench.sensor.make_default_calibration"
# Presets whose shipped table comes from real presses: preset -> (Taxim set, nominal ball radius).
# Taxim's shadow table is not attached: on the held-out R1.5 presses it lowered the contact error
# (3.09 -> 3.01) but raised the ring's (4.50 -> 4.55), which it is meant to lower
# (docs/real-sensors.md).
# gelsight-mini stays synthetic: Taxim's 24 Mini presses sit near the image centre at 640x480,
# not the preset's 320x240 over 20 x 15 mm (docs/real-sensors.md).
REAL_SETS = {"gelsight-r1.5": ("gelsight", 2e-3)}


def make_real_table(sensor_name: str, seed: int) -> CalibrationTable:
    """Fit ``sensor_name``'s table to its real presses; meta holds origin, licence and the
    held-out comparison with Taxim's own table."""
    from tactbench.sensor.fit_report import Ball, calibrate_press_set
    from tactbench.sensor.press_sets import read_datapack
    from tactbench.sensor.taxim_data import TAXIM_LICENCE, TAXIM_VERSION, taxim_set

    sensor = get_sensor(sensor_name)
    set_name, radius = REAL_SETS[sensor_name]
    folder = taxim_set(set_name)
    presses = read_datapack(folder / "dataPack.npz", sensor, radius)
    taxim = load_calibration(folder / "polycalib.npz", sensor)
    table, report = calibrate_press_set(presses, Ball(radius, sensor), holdout=0.2, seed=seed,
                                        taxim=taxim, measure_radius=True)
    meta = {**table.meta, "source": "real",
            "origin": f"taxim {TAXIM_VERSION} wheel, taxim/calib/{set_name}/dataPack.npz "
                      f"({len(presses)} real presses)", "licence": TAXIM_LICENCE,
            "generated_by": f"{COMMAND} --sensor {sensor_name} --seed {seed}",
            **{f"taxim_heldout_{k}": report["taxim"][k] for k in ("contact", "ring", "image")}}
    return replace(table, background=np.rint(table.background), meta=meta)


def make_table(sensor_name: str, n_images: int, seed: int, bins: int) -> CalibrationTable:
    """Fit one sensor's table and add its held-out check to ``meta``."""
    sensor = get_sensor(sensor_name)
    model = PhysicalGelModel()
    table, report = synthetic_calibration(sensor, n_images=n_images, seed=seed, model=model,
                                          bins=bins)
    # Check the table as shipped: the file stores the background as uint8.
    table = CalibrationTable(table.bins, table.coeffs, table.rows, table.cols,
                             np.rint(table.background), table.sensor, table.meta)
    check = heldout_error(table, sensor, model, n=10, seed=seed + 1000)
    meta = {**table.meta, "generated_by": f"{COMMAND} --sensor {sensor_name} --n-images "
                                          f"{n_images} --seed {seed} --bins {bins}",
            "heldout_mae": round(check["mae"], 3), "heldout_mae_max": round(check["mae_max"], 3),
            "heldout_mae_zero_table": round(check["mae_zero_table"], 2),
            "circle_centre_err_px_max": report["centre_err_px_max"],
            "circle_radius_err_px_mean": report["radius_err_px_mean"]}
    return CalibrationTable(table.bins, table.coeffs, table.rows, table.cols, table.background,
                            table.sensor, meta)


def _model_rows() -> list[str]:
    rows = []
    for key, value in PhysicalGelModel().to_dict().items():
        rows.append(f"| `{key}` | {json.dumps(value)} |")
    return rows


def _table_row(path: Path, t: CalibrationTable, real: bool) -> str:
    """The README row of one table (the real-press or the synthetic layout)."""
    m = t.meta
    if real:
        return (f"| `{path.name}` | {t.rows} x {t.cols} | {t.bins} | {m.get('origin')} | "
                f"{m.get('licence')} | {m.get('n_images')} / {m.get('n_heldout')} | "
                f"{m.get('ball_radius_m', 0) * 1e3:.3g} | {m.get('deformation_kernel_scale')} | "
                f"{m.get('heldout_contact')} / {m.get('heldout_ring')} / "
                f"{m.get('heldout_image')} | {m.get('taxim_heldout_contact')} / "
                f"{m.get('taxim_heldout_ring')} / {m.get('taxim_heldout_image')} |")
    return (f"| `{path.name}` | {t.rows} x {t.cols} | {t.bins} | {m.get('n_images')} | "
            f"{m.get('n_samples')} | {m.get('fit_rmse')} | {m.get('heldout_mae')} "
            f"({m.get('heldout_mae_max')}) | {m.get('heldout_mae_zero_table')} | "
            f"{m.get('circle_centre_err_px_max')} / {m.get('circle_radius_err_px_mean')} | "
            f"{path.stat().st_size / 1e6:.2f} MB |")


def _real_section(rows: list[str]) -> list[str]:
    """README lines of the tables fitted to real presses."""
    return [
        "## Tables fitted to real presses",
        "",
        "Fitted by `tactbench calibrate --presses dataPack.npz --ball-radius auto:2mm` on the",
        "real presses of the taxim wheel (installed with `pip install 'tactbench[real]'`, never",
        "copied here): a seeded fifth of the presses is held out, the ball radius and the gel",
        "deformation's kernel scale are chosen on the rest, and the held-out presses are",
        "re-simulated with this table and with Taxim's own `polycalib.npz` (same gels and",
        "background). Mean absolute error in grey levels inside the contact / in the ring out",
        "to twice its radius / over the image (docs/real-sensors.md).",
        "",
        "| file | image (rows x cols) | bins | origin | licence | presses fitted / held out "
        "| ball radius (mm) | kernel scale | held-out MAE | Taxim's table |",
        "|---|---|---|---|---|---|---|---|---|---|",
        *rows,
    ]


def write_readme(folder: Path) -> Path:
    """Rewrite ``folder/README.md`` from the tables found there."""
    lines = [
        "# Shipped calibration tables",
        "",
        "Made by this project's own code: `" + COMMAND + " --sensor all` regenerates every",
        "file here (deterministic for a given seed). The synthetic tables use no third-party",
        "data; the real ones are fitted to Taxim's real presses (below).",
        "",
        "## How they are made",
        "",
        "1. `tactbench.sensor.physical.render_physical` renders ball presses (4 mm diameter",
        "   ball, spherical cap, centres uniform with the whole contact inside the image, depths",
        "   uniform in 0.5-2.0 mm) and one no-contact frame, each with 1 grey level of camera",
        "   noise, quantised to uint8. The model: Lambertian coated gel, three coloured",
        "   directional LEDs at grazing elevation, per-light linear irradiance falloff and",
        "   radial vignetting (so the colour change of a slope depends on pixel position).",
        "2. `tactbench.sensor.calibrate.find_contact_circle` finds each contact circle from the",
        "   image alone (threshold, largest blob, outline circle fit, sub-pixel half-level",
        "   refinement along rays).",
        "3. `tactbench.sensor.calibrate.fit_calibration` bins every contact pixel by slope",
        "   `arcsin(r/R)` and direction, and fits Taxim's 6-term polynomial in pixel position",
        "   per (magnitude, direction) bin and channel by least squares, coarse to fine: each",
        "   bin is shrunk towards the fit of its pooled bin neighbourhood, so sparse bins",
        "   borrow their spatial shape from their neighbours (see the module doc).",
        "4. The table is checked on 10 held-out presses (another seed): `render_tactile` with",
        "   the table as stored (uint8 background; `OpticsConfig` defaults, noise off) against",
        "   the noise-free physical model, mean absolute error over the contact pixels;",
        "   `zero table` is the same error for the bare background.",
        "",
        "## Physical model parameters (`PhysicalGelModel` defaults)",
        "",
        "| parameter | value |",
        "|---|---|",
        *_model_rows(),
        "",
        "Azimuths: image-plane direction towards each light, 0 deg = +columns, 90 deg = +rows.",
        "",
        "## Synthetic tables",
        "",
        "| file | image (rows x cols) | bins | presses | samples | fit RMSE | held-out MAE "
        "(max) | zero table MAE | circle centre err max / radius err mean (px) | size |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    real_rows = []
    for name in SENSORS:
        path = folder / f"{name}.npz"
        if path.is_file():
            t = load_calibration(path, get_sensor(name))
            real = t.meta.get("source") == "real"
            (real_rows if real else lines).append(_table_row(path, t, real))
    lines += [
        "",
        *_real_section(real_rows),
        "",
        "Errors are in grey levels (0-255). The fit RMSE includes the 1-level camera noise and",
        "uint8 rounding of the training frames; the held-out MAE compares two uint8 images, so",
        "about 1/3 level of it is rounding.",
        "",
        "## File format",
        "",
        "`np.savez_compressed` with `coeffs` (bins, bins, 3, 6) float32 in RGB order for the",
        "basis [x^2, y^2, xy, x, y, 1] of raw pixel column x and row y, `bins`, `rows`, `cols`,",
        "`background` (rows, cols, 3) uint8 RGB, `sensor` and `meta` (JSON: provenance, fit",
        "statistics, the physical-model parameters). Bin i of the gradient magnitude covers",
        "[i, i+1) x 0.5 pi / (bins - 1), bin j of the direction atan2(dz/drow, dz/dcol) covers",
        "-pi + [j, j+1) x 2 pi / (bins - 1) (Taxim's convention). Load with",
        "`tactbench.sensor.calibration.load_calibration(path, sensor)`, which also reads Taxim",
        "`polycalib.npz` files.",
        "",
    ]
    out = folder / "README.md"
    out.write_text("\n".join(lines))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sensor", action="append",
                        help=f"preset ({', '.join(SENSORS)}) or 'all'; repeatable "
                             "(default gelsight-mini)")
    parser.add_argument("--out", type=Path, default=None,
                        help="output folder (default: the package's assets/calibration)")
    parser.add_argument("--n-images", type=int, default=60)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--bins", type=int, default=120)
    args = parser.parse_args(argv)
    names = args.sensor or ["gelsight-mini"]
    if "all" in names:
        names = list(SENSORS)
    for name in names:
        get_sensor(name)  # fail early on a typo
    folder = args.out or assets_dir() / "calibration"
    for name in names:
        start = time.perf_counter()
        if name in REAL_SETS:
            table = make_real_table(name, args.seed)
            m = table.meta
            summary = (f"real presses, held-out contact/ring MAE {m['heldout_contact']} / "
                       f"{m['heldout_ring']} (Taxim's table {m['taxim_heldout_contact']} / "
                       f"{m['taxim_heldout_ring']})")
        else:
            table = make_table(name, args.n_images, args.seed, args.bins)
            m = table.meta
            summary = (f"fit RMSE {m['fit_rmse']}, held-out MAE {m['heldout_mae']} (zero "
                       f"table {m['heldout_mae_zero_table']})")
        path = save_calibration(table, folder / f"{name}.npz")
        print(f"{path}: {summary}, {path.stat().st_size / 1e6:.2f} MB, "
              f"{time.perf_counter() - start:.1f} s")
    print(write_readme(folder))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
