"""``tactbench perception train | eval``: make a sensor's perception weights, measure them.

``train`` simulates its own training touches unless ``--data`` names datasets: four runs of
``tactbench generate`` (a separate process, so that this package needs nothing of the simulator
but its files) on the training seeds of all twelve shape categories, with the gel (flat, dome),
the shadows, the camera noise and the press depth (0.5-2 mm) varied. Generation and training
both resume after an interruption.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from tactbench.errors import TactbenchError

if TYPE_CHECKING:  # torch is imported lazily
    from reconstruct.perception.train_unet import UNetTrainConfig

CATEGORIES = "bottle,bowl,camera,guitar,jar,mug,airplane,can,cup,lamp,tin,vase"
FIRST_TRAIN_SEED = 10000
# (file stem, extra generate flags, noise std): the settings the training touches span.
VARIANTS = (
    ("flat", (), 2.0),
    ("flat-shadows", ("--shadows",), 3.0),
    ("dome", ("--dome",), 1.0),
    ("dome-shadows", ("--dome", "--shadows"), 4.0),
)


def simulate_training_touches(work: Path, sensor: str, calibration: str, per_category: int,
                              touches: int, quiet: bool) -> list[Path]:
    """Generate (or resume) the training datasets in ``work``; returns their paths."""
    work.mkdir(parents=True, exist_ok=True)
    paths = []
    for i, (stem, flags, noise) in enumerate(VARIANTS):
        out = work / f"{stem}.h5"
        cmd = [sys.executable, "-m", "tactbench", "generate", "--shapes", CATEGORIES,
               "--per-category", str(per_category), "--first-seed",
               str(FIRST_TRAIN_SEED + 100 * i), "--touches", str(touches), "--press-depth",
               "0.5mm:2mm", "--noise", str(noise), "--sensor", sensor, "--calibration",
               calibration, *flags, "--out", str(out), *(["--quiet"] if quiet else [])]
        if not quiet:
            print(" ".join(cmd[1:]), flush=True)
        if subprocess.run(cmd, check=False).returncode:
            raise TactbenchError(f"generating the training touches {out} failed (see above)")
        paths.append(out)
    return paths


def simulate_presses(work: Path, sensor: str, calibration: str, n: int, quiet: bool) -> Path:
    """Synthetic ball presses of the sensor rendered with ``calibration`` (made once)."""
    out = work / f"presses-{n}.h5"
    if out.is_file():
        return out
    work.mkdir(parents=True, exist_ok=True)
    # --holdout 0: the shipped weights were fitted on all n presses (reproduced exactly)
    cmd = [sys.executable, "-m", "tactbench", "calibrate", "--synthetic", str(n), "--sensor",
           sensor, "--table", calibration, "--holdout", "0", "--presses-out", str(out)]
    if subprocess.run(cmd, check=False, capture_output=quiet).returncode:
        raise TactbenchError(f"rendering the synthetic presses {out} failed")
    return out


def _validation(name: str, paths: list[Path]) -> dict:
    """Mean perception scores over the objects of ``paths`` that training held out
    (procedural seeds with seed % 10 == 9; a press dataset's held-out presses), or over all
    objects of other seedless data."""
    import numpy as np

    from reconstruct.perception.evaluate import touch_scores
    from tactbench.dataset import open_dataset, press_objects

    scores: dict[str, list] = {"depth_mae_um": [], "normal_deg": [], "iou": []}
    for path in paths:
        with open_dataset(path) as ds:
            held = press_objects(ds, "heldout")
            for oid in held or ds.object_ids:
                rec = ds.read(oid)
                if rec.seed is not None and rec.seed % 10 != 9:
                    continue
                s = touch_scores(name, rec.touches, ds.sensor)
                for key in scores:
                    scores[key].extend(s[key].tolist())
    def finite(values: list, reduce) -> float | None:  # noqa: ANN001 - a numpy reduction
        values = [v for v in values if np.isfinite(v)]
        return float(reduce(values)) if values else None

    return {"depth_mae_um": finite(scores["depth_mae_um"], np.mean),
            "normal_median_deg": finite(scores["normal_deg"], np.median),
            "iou": finite(scores["iou"], np.mean), "touches": len(scores["iou"])}


def _check_image_size(kind: str, rows: int, cols: int,
                      config: UNetTrainConfig | None = None) -> None:
    """One line, before any work, when the network (the U-Net of ``config``, a
    UNetTrainConfig) cannot take the sensor's image size."""
    from reconstruct.perception.mlp_poisson import MLPPoissonConfig

    multiple = config.net.multiple if kind == "unet" else MLPPoissonConfig().pool
    if rows % multiple or cols % multiple:
        raise TactbenchError(f"{kind} needs image sides that are multiples of {multiple}; this "
                             f"sensor's images are {rows}x{cols} pixels (crop them to "
                             f"{rows - rows % multiple}x{cols - cols % multiple})")


def _unet_config(args: argparse.Namespace) -> UNetTrainConfig:
    """The U-Net training settings of ``perception train``'s flags (the teacher checked)."""
    from reconstruct.perception.train_unet import UNetTrainConfig, load_teacher

    config = UNetTrainConfig.profile(args.profile)
    if args.profile == "fast" and not args.distil_from:
        raise TactbenchError("--profile fast is distilled: give --distil-from WIDE.pt (the "
                             "weights of a `--profile wide` network)")
    if args.distil_from:
        load_teacher(args.distil_from)
    return dataclasses.replace(config, steps=args.steps or config.steps, seed=args.seed,
                               distil_from=args.distil_from or "")


def _cmd_train(args: argparse.Namespace) -> int:
    import torch
    from tqdm import tqdm

    from reconstruct.perception import weights_path
    from tactbench.dataset import open_dataset, sensor_description

    torch.set_num_threads(args.threads)
    config = _unet_config(args) if args.kind == "unet" else None  # a bad teacher fails first
    for folder in (Path(args.work), *([Path(args.out).parent] if args.out else [])):
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise TactbenchError(f"cannot create {folder} ({exc.strerror}); pass a writable "
                                 "--work / --out") from None
    if args.data:
        paths = [Path(p) for p in args.data.split(",")]
    else:
        sensor = sensor_description(args.sensor)
        _check_image_size(args.kind, int(sensor["rows"]), int(sensor["cols"]), config)
        if args.kind == "mlp-poisson":  # ball presses, as a real sensor would be calibrated
            paths = [simulate_presses(Path(args.work), args.sensor, args.calibration,
                                      args.presses, args.quiet)]
        else:
            paths = simulate_training_touches(Path(args.work), args.sensor, args.calibration,
                                              args.per_category, args.touches, args.quiet)
    with open_dataset(paths[0]) as ds:  # the sensor (a preset or a file's) names the weights
        sensor_name = str(ds.sensor.get("name"))
        _check_image_size(args.kind, int(ds.sensor["rows"]), int(ds.sensor["cols"]), config)
    out = Path(args.out) if args.out else weights_path(args.kind, sensor_name)
    out.parent.mkdir(parents=True, exist_ok=True)
    if args.kind == "mlp-poisson":
        from reconstruct.perception.train_mlp import train_mlp_poisson

        entry = train_mlp_poisson(paths, out, seed=args.seed, steps=args.steps or 4000)
        check = [Path(p) for p in args.validate.split(",")] if args.validate else paths
        entry["validation"] = _validation(f"mlp-poisson:{out}", check)
        _add_manifest(out, entry)
    else:
        from reconstruct.perception.train_unet import (
            choose_mask_logit,
            load_touch_images,
            make_program,
            train_unet,
            write_weights,
        )

        data = load_touch_images(paths, sensor_name)
        bar = tqdm(total=config.steps, desc="unet", unit="step", disable=args.quiet)

        def progress(step: int, losses: dict[str, float]) -> None:
            bar.n = step
            bar.set_postfix({k: f"{v:.4f}" for k, v in losses.items()}, refresh=True)

        payload = train_unet(data, config, Path(args.work) / f"{out.stem}.ckpt", progress)
        bar.close()
        program = make_program(payload, data)
        entry = write_weights(payload, program, sensor_name, out, [str(p) for p in paths],
                              choose_mask_logit(program, data))
        entry["validation"] = _validation(f"unet:{out}", paths)
        _add_manifest(out, entry)
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB); held-out touches: "
          f"{json.dumps(entry['validation'])}")
    return 0


def _add_manifest(out: Path, entry: dict) -> None:
    """Merge ``entry`` into ``manifest.json`` beside the weights, under the file's name."""
    manifest = out.parent / "manifest.json"
    entries = json.loads(manifest.read_text()) if manifest.is_file() else {}
    entries[out.name] = {**entries.get(out.name, {}), **entry}
    manifest.write_text(json.dumps(entries, indent=1, sort_keys=True) + "\n")


def _touch_rows(name: str, ds, touches: int) -> dict[str, dict[str, float]]:  # noqa: ANN001
    """Per category (and ``all``): depth MAE, median normal error, mask IoU, ms per image."""
    import numpy as np

    from reconstruct.perception.evaluate import touch_scores

    rows: dict[str, dict[str, list]] = {}
    for oid in ds.object_ids:
        rec = ds.read(oid, min(touches, ds.n_touches(oid)))
        s = touch_scores(name, rec.touches, ds.sensor)
        row = rows.setdefault(rec.category, {"mae": [], "deg": [], "iou": [], "ms": []})
        row["mae"].extend(s["depth_mae_um"])
        row["deg"].extend(s["normal_deg"])
        row["iou"].extend(s["iou"])
        row["ms"].append(float(s["ms_per_image"]))
    everything = {k: sum((r[k] for r in rows.values()), []) for k in ("mae", "deg", "iou", "ms")}
    return {cat: {"touches": len(r["iou"]), "depth_mae_um": float(np.nanmean(r["mae"])),
                  "normal_median_deg": float(np.nanmedian(r["deg"])),
                  "iou": float(np.mean(r["iou"])), "ms_per_image": float(np.mean(r["ms"]))}
            for cat, r in [*sorted(rows.items()), ("all", everything)]}


def _press_row(name: str, ds) -> dict[str, float]:  # noqa: ANN001
    """Ball-cap figures of ``name`` on a press dataset's held-out presses."""
    import numpy as np

    from reconstruct.perception.evaluate import CAP_FRACTION, press_scores
    from tactbench.dataset import press_objects

    held = press_objects(ds, "heldout")
    if not held:
        raise TactbenchError(f"{ds.path} holds no held-out presses; write it with "
                             "`tactbench calibrate --holdout 0.2 --presses-out`")
    objects = ds.attrs["presses"]["objects"]
    s: dict[str, list] = {"rmse": [], "peak": [], "deg": [], "ms": []}
    for oid in held:
        r = press_scores(name, ds.read(oid).touches, ds.sensor, objects[oid]["circles"])
        s["rmse"].extend(r["depth_rmse_mm"])
        s["peak"].extend(r["peak_rel_err"])
        s["deg"].extend(r["normal_deg"])
        s["ms"].append(float(r["ms_per_image"]))
    return {"presses": len(s["rmse"]), "cap_fraction": CAP_FRACTION,
            "depth_rmse_mm": float(np.mean(s["rmse"])),
            "peak_rel_err": float(np.mean(s["peak"])),
            "normal_median_deg": float(np.nanmedian(s["deg"])),
            "ms_per_image": float(np.mean(s["ms"]))}


def _cmd_eval(args: argparse.Namespace) -> int:
    from tactbench.dataset import open_dataset

    names = [n.strip() for n in str(args.perception).split(",")]
    if not all(names):
        raise TactbenchError(f"--perception {args.perception!r} names an empty perception; "
                             "give e.g. unet or mlp-poisson:FILE.pt")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    with open_dataset(args.data) as ds:
        presses = "presses" in ds.attrs
        results = {n: _press_row(n, ds) if presses else _touch_rows(n, ds, args.touches)
                   for n in names}
    if presses:
        print(f"held-out ball presses of {args.data}: depth RMSE inside 0.85 of the contact "
              "radius, peak-depth error relative to the press depth\n")
        print("| perception | presses | depth RMSE (mm) | peak-depth error | median normal "
              "error (deg) | ms/image |")
        print("|---|---|---|---|---|---|")
        for n, r in results.items():
            print(f"| {n} | {r['presses']} | {r['depth_rmse_mm']:.3f} | "
                  f"{100 * r['peak_rel_err']:.1f} % | {r['normal_median_deg']:.2f} | "
                  f"{r['ms_per_image']:.1f} |")
    else:
        for n, rows in results.items():
            print(f"perception {n} on {args.data} (first {args.touches} touches)\n")
            print("| category | touches | depth MAE (um) | median normal error (deg) | mask IoU "
                  "| ms/image |")
            print("|---|---|---|---|---|---|")
            for cat, r in rows.items():
                print(f"| {cat} | {r['touches']} | {r['depth_mae_um']:.1f} | "
                      f"{r['normal_median_deg']:.2f} | {r['iou']:.3f} | "
                      f"{r['ms_per_image']:.1f} |")
    if args.json:
        Path(args.json).write_text(json.dumps({"data": str(args.data), "perception": results},
                                              indent=1) + "\n")
        print(f"wrote {args.json}")
    return 0


def _preview(rgb, height, mask):  # noqa: ANN001, ANN202
    """image | indentation (colour-mapped, 0 to its maximum) | mask, as one BGR image."""
    import cv2
    import numpy as np

    top = float(height.max()) or 1.0
    depth = cv2.applyColorMap(np.uint8(np.clip(height / top, 0, 1) * 255), cv2.COLORMAP_VIRIDIS)
    masked = np.repeat(mask[..., None].astype(np.uint8) * 255, 3, axis=-1)
    return np.concatenate([cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), depth, masked], axis=1)


def _cmd_perceive(args: argparse.Namespace) -> int:
    import cv2
    import numpy as np

    from reconstruct.perception import load_perception, split_name
    from tactbench.dataset import sensor_description
    from tactbench.images import read_frame

    sensor = sensor_description(args.sensor)
    kind, _ = split_name(args.perception)
    if kind == "oracle":
        raise TactbenchError("the oracle perception needs simulated maps; give --perception "
                             "unet, mlp-poisson or KIND:PATH")
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise TactbenchError(f"cannot create {out} ({exc.strerror}); pass a writable --out"
                             ) from None
    shape = (sensor["name"], sensor["rows"], sensor["cols"])
    frame = read_frame(args.no_contact, *shape, "--no-contact")
    images = [read_frame(p, *shape) for p in args.images]
    perception = load_perception(args.perception, sensor)
    for p, img in zip(args.images, images, strict=True):
        geo = perception(img[None], frame)
        stem = out / Path(p).stem
        np.savez_compressed(f"{stem}.npz", height=geo.height[0], normal=geo.normal[0],
                            mask=geo.mask[0])
        cv2.imwrite(f"{stem}.png", _preview(img, geo.height[0], geo.mask[0]))
        print(f"{stem}.npz: peak indentation {geo.height[0].max() * 1e3:.3f} mm, "
              f"{int(geo.mask[0].sum())} contact pixels")
    return 0


def add_perceive_command(subparsers: argparse._SubParsersAction) -> None:
    """Add ``perceive``: a real sensor's images -> indentation, normals, contact mask."""
    p = subparsers.add_parser(
        "perceive", help="turn tactile images into gel indentation, normals and contact mask",
        description="For each image, write NAME.npz (height: gel indentation in metres (H, W) "
        "float32; normal (H, W, 3); mask (H, W) bool) and NAME.png (image | indentation | "
        "mask) into --out.")
    p.add_argument("images", nargs="+", help="tactile images (PNG/JPG) of the sensor")
    p.add_argument("--no-contact", required=True, metavar="FRAME",
                   help="the sensor's image with nothing touching it")
    p.add_argument("--sensor", default="gelsight-mini", help="preset or JSON sensor file")
    p.add_argument("--perception", default="mlp-poisson",
                   help="unet | mlp-poisson | KIND:PATH (weights of `perception train`)")
    p.add_argument("--out", default="perceived", help="output folder")
    p.set_defaults(func=_cmd_perceive)


def add_perception_commands(subparsers: argparse._SubParsersAction) -> None:
    """Add ``perception`` with its ``train`` and ``eval`` subcommands."""
    p = subparsers.add_parser("perception", help="tactile images -> depth, normals, mask")
    sub = p.add_subparsers(dest="perception_command", required=True)
    t = sub.add_parser("train", help="train a sensor's perception (default: the shipped one)")
    t.add_argument("--kind", choices=("unet", "mlp-poisson"), default="unet")
    t.add_argument("--sensor", default="gelsight-mini")
    t.add_argument("--calibration", default="default",
                   help="default | PATH to your sensor's .npz (from `tactbench calibrate`)")
    t.add_argument("--data", default=None, help="comma list of datasets to train on instead")
    t.add_argument("--work", default="perception_work", help="training touches, checkpoints")
    t.add_argument("--per-category", type=int, default=10, help="objects per category/variant")
    t.add_argument("--touches", type=int, default=12, help="touches per object")
    t.add_argument("--steps", type=int, default=None,
                   help="optimiser steps (default: U-Net wide 3000, fast 5000, mlp-poisson 4000)")
    t.add_argument("--profile", choices=("wide", "fast"), default="wide",
                   help="U-Net: wide (a decoder per output) or fast (one decoder, the shipped "
                   "shape, distilled from a wide one's --distil-from)")
    t.add_argument("--distil-from", default=None, metavar="WEIGHTS",
                   help="U-Net: a teacher's weights file whose outputs the network also learns")
    t.add_argument("--presses", type=int, default=60,
                   help="synthetic ball presses for mlp-poisson (without --data)")
    t.add_argument("--validate", default=None,
                   help="datasets to report held-out accuracy on (default: the training data)")
    t.add_argument("--threads", type=int, default=1, help="torch threads")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--out", default=None,
                   help="weights file (default: assets/perception/<sensor>-<kind>.pt)")
    t.add_argument("--quiet", action="store_true")
    t.set_defaults(func=_cmd_train)
    e = sub.add_parser("eval", help="accuracy of a perception on a dataset, per category")
    e.add_argument("--data", required=True,
                   help="dataset written by `tactbench generate`, or a press dataset of "
                   "`tactbench calibrate --presses-out` (scored on its held-out presses)")
    e.add_argument("--perception", default="unet",
                   help="unet | mlp-poisson | KIND:PATH, or a comma list of them")
    e.add_argument("--touches", type=int, default=20, help="first touches of each object")
    e.add_argument("--json", default=None, metavar="FILE", help="also write the figures as JSON")
    e.set_defaults(func=_cmd_eval)
