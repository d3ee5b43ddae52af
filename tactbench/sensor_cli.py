"""``tactbench sensors`` and ``tactbench calibrate``: describe a sensor, fit its optics."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from tactbench.errors import TactbenchError
from tactbench.outputs import atomic_write, image_path, writable_folder
from tactbench.units import parse_length

FIGURE_PRESSES = 4  # held-out presses drawn in the calibration figure


def _cmd_sensors(args: argparse.Namespace) -> int:
    from tactbench.sensor.presets import SENSORS, get_sensor

    specs = [get_sensor(args.file)] if args.file else list(SENSORS.values())
    print("| sensor | image (cols x rows) | pixel (mm) | area (mm) | gel | camera offset (mm) |")
    print("|---|---|---|---|---|---|")
    for s in specs:
        gel = s.gel if s.gel == "flat" else f"dome {s.dome_height * 1e3:g} mm"
        print(f"| {s.name} | {s.cols} x {s.rows} | {s.pixel_size * 1e3:.4g} | "
              f"{s.width * 1e3:.1f} x {s.height * 1e3:.1f} | {gel} | "
              f"{s.camera_offset * 1e3:g} |")
    if not args.file:
        print("\nor a JSON sensor file: {\"name\", \"rows\", \"cols\", \"pixel_size\"} "
              "(+ camera_offset, gel, dome_height); see docs/real-sensors.md")
    return 0


def _ball_radius(text: str) -> tuple[float, bool]:
    """(radius m, measure it from the presses?) of ``--ball-radius 2mm | auto | auto:2mm``."""
    auto = str(text).startswith("auto")
    nominal = str(text).partition(":")[2] if auto else text
    radius = parse_length(nominal or "2mm", "--ball-radius")
    if not 1e-4 <= radius <= 2e-2:
        raise TactbenchError(f"--ball-radius {text} is outside 0.1-20 mm")
    return radius, auto


def _check_outputs(args: argparse.Namespace) -> None:
    """Every output path checked before any work."""
    if not str(args.out).endswith(".npz"):
        raise TactbenchError(f"--out {args.out} must end in .npz; rename it")
    writable_folder(Path(args.out).parent, "--out")
    if args.report:
        writable_folder(Path(args.report).parent, "--report")
    if args.figure:
        image_path(Path(args.figure), "--figure")
    if args.presses_out:
        out = Path(args.presses_out)
        writable_folder(out.parent, "--presses-out")
        if out.exists():
            raise TactbenchError(f"{out} exists; use a new --presses-out or delete it")


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from tactbench.sensor.calibration import load_calibration, save_calibration
    from tactbench.sensor.presets import get_sensor

    sensor = get_sensor(args.sensor)
    radius, auto = _ball_radius(args.ball_radius)
    if not 0 <= args.holdout < 1:
        raise TactbenchError(f"--holdout {args.holdout} must be in [0, 1); 0.2 holds out a "
                             "fifth of the presses")
    if not 16 <= args.bins <= 250:
        raise TactbenchError(f"--bins {args.bins} is outside 16-250; Taxim uses 125")
    _check_outputs(args)
    if args.synthetic:
        return _synthetic(args, sensor, radius)
    from tactbench.sensor.fit_report import Ball, calibrate_press_set, format_report
    from tactbench.sensor.press_sets import read_press_set
    from tactbench.sensor.shadow_table import load_shadow_table

    taxim = load_calibration(args.compare_taxim, sensor) if args.compare_taxim else None
    shadows = load_shadow_table(args.shadow_table) if args.shadow_table else None
    presses = read_press_set(sensor, radius, presses=args.presses, images=args.images,
                             background=args.background)
    table, report = calibrate_press_set(presses, Ball(radius, sensor), holdout=args.holdout,
                                        seed=args.seed, bins=args.bins, taxim=taxim,
                                        measure_radius=auto, shadows=shadows)
    ball = Ball(report["ball_radius"], sensor)
    save_calibration(table, args.out)
    kept = report.get("shadows", {}).get("kept")
    print(f"wrote {args.out} ({table.bins} bins) from {len(report['train'])} of "
          f"{len(presses)} presses; ball radius {ball.radius * 1e3:.3g} mm, deformation "
          f"kernels x{report['kernel_scale']:g}"
          + ("" if kept is None else f", shadow table {'kept' if kept else 'not kept'} "
             f"(training error {report['shadows']['train_error']})"))
    if report["heldout"]:
        print(format_report(report))
    if args.report:
        atomic_write(Path(args.report), (json.dumps(report, indent=1) + "\n").encode())
        print(f"wrote {args.report}")
    if report["heldout"]:
        figure = Path(args.figure or Path(args.out).with_suffix(".png"))
        _figure(presses, report, table, taxim, ball, image_path(figure, "--figure"))
        print(f"wrote {figure}")
    if args.presses_out:
        from tactbench.dataset.presses import write_press_dataset
        from tactbench.sensor.deformation import DeformationConfig, calibrated_deformation
        from tactbench.sensor.fit_report import press_gels

        gels = press_gels(presses, ball, calibrated_deformation(DeformationConfig(), table.meta))
        split = write_press_dataset(Path(args.presses_out), presses, ball, args.holdout,
                                    args.seed, gels)
        print(f"wrote {args.presses_out}: {len(split['train'])} training and "
              f"{len(split['heldout'])} held-out presses")
    return 0


def _figure(presses, report: dict, table, taxim, ball, out: Path) -> None:  # noqa: ANN001
    """real | ours | Taxim | |ours - real| for the first held-out presses."""
    import numpy as np

    from tactbench.sensor.deformation import DeformationConfig, calibrated_deformation
    from tactbench.sensor.fit_report import render_press, with_background
    from tactbench.show import image_grid_figure

    deformation = calibrated_deformation(DeformationConfig(), table.meta)
    rows = []
    for name in report["heldout"][:FIGURE_PRESSES]:
        k = presses.names.index(name)
        real, circle = presses.images[k], presses.circles[k]
        ours = render_press(circle, table, ball, deformation)
        panels = [(real, "real"), (ours, "ours")]
        if taxim is not None:
            panels.append((render_press(circle, with_background(taxim, table), ball,
                                        deformation), "Taxim's table"))
        diff = np.abs(ours.astype(np.float32) - real.astype(np.float32)).mean(-1)
        panels.append((diff, "|ours - real| (grey)"))
        rows.append((name, panels))
    image_grid_figure(rows, out)


def _synthetic(args: argparse.Namespace, sensor, radius: float) -> int:  # noqa: ANN001
    """``--synthetic N``: fit from presses of the physical model, or (``--presses-out``) write
    presses rendered with ``--table`` as a dataset."""
    from tactbench.sensor.calibrate import synthetic_calibration
    from tactbench.sensor.calibration import load_calibration, save_calibration

    if args.presses_out:
        from tactbench.dataset.presses import synthetic_press_set, write_press_dataset
        from tactbench.sensor.fit_report import Ball

        table = load_calibration(args.table, sensor)
        presses, gels = synthetic_press_set(sensor, table, args.synthetic, args.seed, radius)
        split = write_press_dataset(Path(args.presses_out), presses, Ball(radius, sensor),
                                    args.holdout, args.seed, gels)
        print(f"wrote {args.presses_out}: {args.synthetic} presses rendered with the "
              f"{args.table} lookup table ({len(split['heldout'])} held out)")
        return 0
    table, report = synthetic_calibration(sensor, n_images=args.synthetic, seed=args.seed)
    save_calibration(table, args.out)
    print(f"wrote {args.out} from {args.synthetic} synthetic presses: {report}")
    return 0


def add_sensor_commands(sub: argparse._SubParsersAction) -> None:
    """Add ``sensors`` and ``calibrate``."""
    sen = sub.add_parser("sensors", help="list the sensor presets (or check a sensor file)")
    sen.add_argument("file", nargs="?", default=None, help="a JSON sensor file to check")
    sen.set_defaults(func=_cmd_sensors)

    cal = sub.add_parser(
        "calibrate", help="fit an optical lookup table from ball presses, scored on held-out "
        "presses", description="Fit a Taxim-style lookup table (and the gel deformation's "
        "kernel scale) from ball presses; a seeded --holdout part of the presses is left out of "
        "the fit and re-simulated to measure the table (docs/real-sensors.md).")
    cal.add_argument("images", nargs="*", help="ball-press images (PNG/JPG)")
    cal.add_argument("--background", default=None, help="no-contact image")
    cal.add_argument("--presses", default=None, metavar="FILE",
                     help="a CSV press list (image,cx,cy,r_px; with --background) or Taxim's "
                     "dataPack.npz, instead of IMAGES")
    cal.add_argument("--ball-radius", default="2mm",
                     help="radius of the pressed ball (2mm), or auto / auto:2mm to measure it "
                     "from the training presses")
    cal.add_argument("--sensor", default="gelsight-mini", help="preset or JSON sensor file")
    cal.add_argument("--holdout", type=float, default=0.2,
                     help="fraction of the presses held out of the fit (seeded by --seed)")
    cal.add_argument("--bins", type=int, default=125, help="table bins per angle (Taxim: 125)")
    cal.add_argument("--compare-taxim", default=None, metavar="POLYCALIB",
                     help="also score this Taxim polycalib.npz on the same held-out presses")
    cal.add_argument("--shadow-table", default=None, metavar="SHADOWTABLE",
                     help="Taxim's measured shadowTable.npz: kept with the table (and rendered "
                     "by generate) when it lowers the training presses' error")
    cal.add_argument("--report", default=None, metavar="FILE.json",
                     help="write the held-out comparison as JSON")
    cal.add_argument("--figure", default=None, metavar="PNG",
                     help="real | ours | Taxim | |ours - real| (default: --out with .png)")
    cal.add_argument("--synthetic", type=int, default=0, metavar="N",
                     help="fit from N presses rendered with the physical gel model instead")
    cal.add_argument("--seed", type=int, default=0)
    cal.add_argument("--out", default="calibration.npz")
    cal.add_argument("--presses-out", default=None, metavar="FILE.h5",
                     help="also write the presses as a dataset with their split (for "
                     "`tactbench perception train --kind mlp-poisson --data`); with "
                     "--synthetic N they are rendered with the simulator's optics and --table")
    cal.add_argument("--table", default="default",
                     help="lookup table for synthetic --presses-out (default: the shipped one)")
    cal.set_defaults(func=_cmd_calibrate)
