"""The ``tactbench`` command line: the one place that wires the stages together."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from tactbench import __version__
from tactbench.errors import TactbenchError
from tactbench.eval.commands import add_commands as add_eval_commands
from tactbench.executor import add_executor_arguments, pin_cpu_paths
from tactbench.outputs import image_path, writable_folder
from tactbench.sensor_cli import add_sensor_commands
from tactbench.units import parse_length_range


def _cmd_generate(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from tactbench.executor import ExecutorConfig
    from tactbench.pipeline import GenerateConfig, generate
    from tactbench.sensor.optics import OpticsConfig
    from tactbench.shapes import resolve_shapes

    ExecutorConfig(args.executor, args.jobs, args.address)  # checked before any work
    lo, hi = parse_length_range(args.press_depth, "--press-depth")
    if not 0 < lo <= hi <= 5e-3:
        raise TactbenchError(
            f"--press-depth {args.press_depth} is outside (0, 5mm]; GelSight presses are 0.5-2mm"
        )
    if not 1 <= args.touches <= args.max_touches:
        raise TactbenchError(
            f"--touches {args.touches} must be between 1 and the cap {args.max_touches}"
        )
    if args.oversample < 1:
        raise TactbenchError(f"--oversample {args.oversample} must be at least 1")
    base = GenerateConfig(sensor=args.sensor, calibration=args.calibration, scale=args.scale,
                          seed=args.seed)
    contact = replace(
        base.contact,
        touches=args.touches,
        max_touches=args.max_touches,
        oversample=args.oversample,
        press_depth=hi if lo == hi else (lo + hi) / 2,
        press_depth_range=None if lo == hi else (lo, hi),
        dome=args.dome,
    )
    if not 0 <= args.noise <= 50:
        raise TactbenchError(f"--noise {args.noise} grey levels is outside 0-50; the default is 2")
    optics = replace(OpticsConfig(), shadows=args.shadows, noise_std=args.noise)
    config = replace(base, contact=contact, optics=optics)
    specs = resolve_shapes(args.shapes, args.per_category, args.first_seed, args.up_axis)
    out = Path(args.out)
    writable_folder(out.parent, "--out")
    _note_other_objects(out, [s.object_id for s in specs])
    results = generate(specs, config, out, jobs=args.jobs, show_progress=not args.quiet,
                       executor=args.executor, address=args.address)
    failed = [r for r in results if "error" in r]
    for r in results:
        for w in r.get("warnings", []):
            print(f"warning: {r['object_id']}: {w}", file=sys.stderr)
    for r in failed:
        print(f"error: {r['error']}", file=sys.stderr)
    if not out.exists():
        print(f"error: no object could be simulated; nothing was written to {out}",
              file=sys.stderr)
        return 1
    done = len(specs) - len(failed)
    print(f"wrote {out}: {done} of {len(specs)} objects ({len(results)} simulated now)")
    return 1 if failed else 0


def _note_other_objects(out: Path, ids: list[str]) -> None:
    """Say so when ``out`` already holds objects this run does not make (they are kept)."""
    if not out.is_file():
        return
    from tactbench.dataset import open_dataset

    try:
        with open_dataset(out) as ds:
            others = sorted(set(ds.object_ids) - set(ids))
    except TactbenchError:
        return  # the writer names what is wrong with the file
    if others:
        print(f"note: {out} already holds {len(others)} other object(s) ({', '.join(others[:3])}"
              f"{', ...' if len(others) > 3 else ''}); the new ones are added beside them "
              "(use a new --out for a separate set)", file=sys.stderr)


def _cmd_info(args: argparse.Namespace) -> int:
    import pandas as pd

    from tactbench.dataset import open_dataset

    with open_dataset(args.file) as ds:
        table = pd.DataFrame(ds.summary())
        attrs = ds.attrs
        sensor = ds.sensor
    print(f"{args.file}: {len(table)} objects, sensor {sensor.get('name')} "
          f"{sensor.get('rows')}x{sensor.get('cols')}, schema v{attrs.get('schema_version')}")
    if len(table):
        print(table.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    return 0


def _cmd_show(args: argparse.Namespace) -> int:
    from tactbench.dataset import open_dataset
    from tactbench.show import touch_figure

    if args.touches < 1:
        raise TactbenchError(f"--touches {args.touches}: show at least 1 touch")
    with open_dataset(args.file) as ds:
        object_id = args.object or (ds.object_ids or [""])[0]
        out = image_path(Path(args.out or f"{object_id}.png"), "--out")
        record = ds.read(object_id)
        sensor = ds.sensor
    perceived = None
    if args.perception:
        from tactbench.eval.registry import perceive

        first = record.touches.head(args.touches)
        depth, _, mask = perceive(args.perception, first, sensor)
        perceived = (args.perception, depth, mask)
    touch_figure(record, out, n_touches=args.touches, perceived=perceived,
                 camera_offset=float(sensor.get("camera_offset", 0.02)))
    print(f"wrote {out}")
    return 0


def _cmd_import_record(args: argparse.Namespace) -> int:
    from functools import partial

    from tactbench.dataset.ta_record import import_record
    from tactbench.eval.registry import perceive
    from tactbench.images import read_frame
    from tactbench.sensor.presets import get_sensor

    out = Path(args.out)
    writable_folder(out.parent, "--out")
    spec = get_sensor(args.sensor)
    seeing, frame = None, None
    if args.no_contact:
        frame = read_frame(args.no_contact, spec.name, spec.rows, spec.cols, "--no-contact")
    if args.perception:
        seeing = partial(perceive, args.perception, sensor=spec.to_dict())

    rec = import_record(args.dir, out, object_id=args.object, category=args.category,
                        prompt=args.prompt, scale=args.scale, json_name=args.json,
                        sensor=args.sensor, perceive=seeing, no_contact=frame)
    for w in rec.warnings:
        print(f"warning: {rec.object_id}: {w}", file=sys.stderr)
    print(f"wrote {out}: object {rec.object_id} with {rec.n_touches} touches from {rec.source}")
    return 0


def _cmd_export_record(args: argparse.Namespace) -> int:
    from tactbench.dataset.ta_export import export_record

    out = export_record(args.file, args.object, args.dir, scale=args.scale, touches=args.touches)
    print(f"wrote TouchAnything record {out} (world scale {args.scale:g} units per metre)")
    return 0


DEMO_METHODS = "touchanything,tactile-only,touchsdf,poisson,hull"
DEMO_MINUTES = 4  # measured: 3.5 min on a quiet 2-core AMD EPYC (README)


def _cmd_demo(args: argparse.Namespace) -> int:
    """generate ci -> eval (touchanything and the baselines) -> table + figure."""
    out = Path(args.out)
    data = out / "ci.h5"
    quiet = ["--quiet"] if args.quiet else []
    print(f"demo: 1/2 simulating the six ci objects (40 touches each) into {data}; 2/2 "
          f"reconstructing each from 20 touches with {args.methods.replace(',', ', ')} and "
          f"scoring them (EMD table and figure in {out / 'results'}); about {DEMO_MINUTES} "
          "min on 2 cores, the progress lines say how long is left")
    code = main(["generate", "--shapes", "ci", "--touches", "40", "--jobs", str(args.jobs),
                 "--out", str(data), *quiet])
    if code:
        return code
    return main(["eval", "--data", str(data), "--method", args.methods, "--touches", "20",
                 "--profile", "cpu-fast", "--jobs", str(args.jobs), "--out",
                 str(out / "results"), *quiet])


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    parser = argparse.ArgumentParser(
        prog="tactbench", description="Simulated GelSight touches and a reconstruction benchmark."
    )
    parser.add_argument("--version", action="version", version=f"tactbench {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    _add_generate(sub)
    _add_inspect(sub)
    add_sensor_commands(sub)
    _add_records(sub)
    add_eval_commands(sub)
    add_plugin_commands(sub)
    _add_demo(sub)
    return parser


def _add_generate(sub: argparse._SubParsersAction) -> None:
    """``generate``: simulate touches on meshes."""
    gen = sub.add_parser("generate", help="simulate touches on meshes and write an HDF5 dataset")
    gen.add_argument("--shapes", default="ci",
                     help="ci | bench-v1 | open-v1 | ci-open | comma list of categories | "
                          "folder or manifest PATH")
    gen.add_argument("--per-category", type=int, default=None,
                     help="objects per category (category lists and named sets)")
    gen.add_argument("--first-seed", type=int, default=0,
                     help="first shape seed of a category list (training seeds: 10000+)")
    gen.add_argument("--up-axis", default=None,
                     help="the mesh files' axis that points up: y (default, as ShapeNet), z "
                          "(most robotics meshes), x, or --up-axis=-z etc.; a manifest's up "
                          "column wins")
    gen.add_argument("--touches", type=int, default=50, help="touches kept per object")
    gen.add_argument("--max-touches", type=int, default=300, help="cap on touches per object")
    gen.add_argument("--oversample", type=float, default=5.0,
                     help="Poisson-disk candidates per requested touch")
    gen.add_argument("--sensor", default="gelsight-mini", help="preset or JSON sensor file")
    gen.add_argument("--calibration", default="default", help="default | PATH to a .npz table")
    gen.add_argument("--press-depth", default="1mm", help="e.g. 1mm, or a range 0.5mm:2mm")
    gen.add_argument("--scale", type=float, default=0.2,
                     help="metres per normalised unit (bbox diagonal), default 0.2")
    gen.add_argument("--dome", action="store_true", help="dome-shaped gel instead of flat")
    gen.add_argument("--shadows", action="store_true", help="render contact shadows")
    gen.add_argument("--noise", type=float, default=2.0,
                     help="std of the camera noise, grey levels (default 2)")
    gen.add_argument("--seed", type=int, default=0)
    gen.add_argument("--jobs", type=int, default=1, help="parallel processes (local Ray: CPUs)")
    add_executor_arguments(gen)
    gen.add_argument("--out", default="out/ci.h5")
    gen.add_argument("--quiet", action="store_true", help="no progress bar")
    gen.set_defaults(func=_cmd_generate)


def _add_inspect(sub: argparse._SubParsersAction) -> None:
    """``info`` and ``show``: look at a dataset."""
    info = sub.add_parser("info", help="table of the objects and touches in a dataset")
    info.add_argument("file")
    info.set_defaults(func=_cmd_info)

    show = sub.add_parser("show", help="figure of an object's tactile images and touches")
    show.add_argument("file")
    show.add_argument("--object", default=None, help="object id (default: the first)")
    show.add_argument("--touches", type=int, default=6, help="touches to show")
    show.add_argument("--out", default=None, help="PNG path (default: <object>.png)")
    show.add_argument("--perception", default=None,
                      help="also draw what this perception (unet, mlp-poisson, KIND:PATH) sees "
                      "beside the true contact depth and mask")
    show.set_defaults(func=_cmd_show)


def _add_records(sub: argparse._SubParsersAction) -> None:
    """``import-record`` and ``export-record``: TouchAnything record folders."""
    imp = sub.add_parser("import-record",
                         help="convert a TouchAnything record folder into an HDF5 dataset")
    imp.add_argument("dir", help="record folder (meta_data.json, *_depth.npy, ...)")
    imp.add_argument("--out", required=True, help="dataset .h5 to write (or add the object to)")
    imp.add_argument("--json", default="meta_data.json", help="metadata file name in DIR")
    imp.add_argument("--scale", type=float, default=None,
                     help="record length units per metre (default: inferred; 8 for the sample)")
    imp.add_argument("--object", default=None, help="object id (default: the folder name)")
    imp.add_argument("--category", default="unknown")
    imp.add_argument("--prompt", default="an object")
    imp.add_argument("--sensor", default="gelsight-mini", help="preset or JSON sensor file")
    imp.add_argument("--perception", default=None,
                     help="unet | mlp-poisson | KIND:PATH: perceive depth, normals and mask from "
                     "the images (the record may then lack its depth, normal and mask files)")
    imp.add_argument("--no-contact", default=None, metavar="IMAGE",
                     help="the sensor's image with nothing touching it (needed by --perception)")
    imp.set_defaults(func=_cmd_import_record)

    exp = sub.add_parser("export-record",
                         help="write an object's touches as a TouchAnything record folder")
    exp.add_argument("file", help="dataset .h5")
    exp.add_argument("dir", help="new record folder")
    exp.add_argument("--object", required=True, help="object id")
    exp.add_argument("--scale", type=float, default=8.0,
                     help="record length units per metre (8, as the official records)")
    exp.add_argument("--touches", type=int, default=None, help="first K touches (default: all)")
    exp.set_defaults(func=_cmd_export_record)


def _add_demo(sub: argparse._SubParsersAction) -> None:
    """``demo``: the README's main command."""
    demo = sub.add_parser(
        "demo", help="simulate the ci set, reconstruct it with touchanything and the baselines, "
        "print the EMD table and write the figure (~5 min on 2 cores)")
    demo.add_argument("--out", default="demo", help="folder for the dataset and results")
    demo.add_argument("--jobs", type=int, default=2, help="parallel worker processes")
    demo.add_argument("--methods", default=DEMO_METHODS, help="comma-separated methods")
    demo.add_argument("--quiet", action="store_true", help="no per-object progress lines")
    demo.set_defaults(func=_cmd_demo)


COMMANDS_GROUP = "tactbench.commands"


def add_plugin_commands(subparsers: argparse._SubParsersAction) -> None:
    """Subcommands of installed packages: each ``tactbench.commands`` entry point names a
    function ``add_commands(subparsers)``. One that fails to load is named on stderr, once,
    and left out; the other commands still work."""
    from importlib.metadata import entry_points

    for ep in sorted(entry_points(group=COMMANDS_GROUP), key=lambda e: e.name):
        try:
            ep.load()(subparsers)
        except Exception as exc:  # a broken plugin must not take the CLI down
            print(f"warning: commands of {ep.name!r} ({ep.value}) not loaded: "
                  f"{type(exc).__name__}: {exc}; reinstall the package that provides them",
                  file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; user errors print one line and exit with status 2."""
    pin_cpu_paths()  # before anything imports torch
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra and not getattr(args, "passes_extra", False):
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    args.extra = extra
    try:
        return int(args.func(args) or 0)
    except TactbenchError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted; rerun the same command to resume", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into a reader that stopped (`| head`): no traceback
        try:  # and none at exit either, when Python flushes the closed stdout
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError):  # stdout is not a file (embedded, captured)
            pass
        return 1


if __name__ == "__main__":
    sys.exit(main())
