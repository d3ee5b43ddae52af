"""``tactbench perception train | eval``: make a sensor's perception weights, measure them.

``train`` simulates its own training touches unless ``--data`` names datasets: four runs of
``tactbench generate`` (a separate process, so that this package needs nothing of the simulator
but its files) on the training seeds of all twelve shape categories, with the gel (flat, dome),
the shadows, the camera noise and the press depth (0.5-2 mm) varied. Generation and training
both resume after an interruption.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

from tactbench.errors import TactbenchError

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
    cmd = [sys.executable, "-m", "tactbench", "calibrate", "--synthetic", str(n), "--sensor",
           sensor, "--table", calibration, "--presses-out", str(out)]
    if subprocess.run(cmd, check=False, capture_output=quiet).returncode:
        raise TactbenchError(f"rendering the synthetic presses {out} failed")
    return out


def _validation(name: str, paths: list[Path]) -> dict:
    """Mean perception scores over the objects of ``paths`` that training held out
    (procedural seeds with seed % 10 == 9), or over all objects of seedless data (presses)."""
    import numpy as np

    from reconstruct.perception.evaluate import touch_scores
    from tactbench.dataset import open_dataset

    scores: dict[str, list] = {"depth_mae_um": [], "normal_deg": [], "iou": []}
    for path in paths:
        with open_dataset(path) as ds:
            for oid in ds.object_ids:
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


def _cmd_train(args: argparse.Namespace) -> int:
    import torch
    from tqdm import tqdm

    from reconstruct.perception import weights_path

    torch.set_num_threads(args.threads)
    out = Path(args.out) if args.out else weights_path(args.kind, args.sensor)
    for folder in (Path(args.work), out.parent):
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise TactbenchError(f"cannot create {folder} ({exc.strerror}); pass a writable "
                                 "--work / --out") from None
    if args.data:
        paths = [Path(p) for p in args.data.split(",")]
    elif args.kind == "mlp-poisson":  # ball presses, as a real sensor would be calibrated
        paths = [simulate_presses(Path(args.work), args.sensor, args.calibration, args.presses,
                                  args.quiet)]
    else:
        paths = simulate_training_touches(Path(args.work), args.sensor, args.calibration,
                                          args.per_category, args.touches, args.quiet)
    if args.kind == "mlp-poisson":
        from reconstruct.perception.train_mlp import train_mlp_poisson

        entry = train_mlp_poisson(paths, out, seed=args.seed)
        check = [Path(p) for p in args.validate.split(",")] if args.validate else paths
        entry["validation"] = _validation(f"mlp-poisson:{out}", check)
        _add_manifest(out, entry)
    else:
        from reconstruct.perception.train_unet import (
            UNetTrainConfig,
            choose_mask_logit,
            load_touch_images,
            train_unet,
            write_weights,
        )

        data = load_touch_images(paths, args.sensor)
        config = UNetTrainConfig(steps=args.steps, seed=args.seed)
        bar = tqdm(total=config.steps, desc="unet", unit="step", disable=args.quiet)

        def progress(step: int, losses: dict[str, float]) -> None:
            bar.n = step
            bar.set_postfix({k: f"{v:.4f}" for k, v in losses.items()}, refresh=True)

        payload = train_unet(data, config, Path(args.work) / f"{out.stem}.ckpt", progress)
        bar.close()
        entry = write_weights(payload, args.sensor, out, [str(p) for p in paths],
                              choose_mask_logit(payload, data))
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


def _cmd_eval(args: argparse.Namespace) -> int:
    import numpy as np

    from reconstruct.perception.evaluate import touch_scores
    from tactbench.dataset import open_dataset

    rows: dict[str, dict[str, list]] = {}
    with open_dataset(args.data) as ds:
        for oid in ds.object_ids:
            rec = ds.read(oid, min(args.touches, ds.n_touches(oid)))
            s = touch_scores(args.perception, rec.touches, ds.sensor)
            row = rows.setdefault(rec.category, {"mae": [], "deg": [], "iou": [], "ms": []})
            row["mae"].extend(s["depth_mae_um"])
            row["deg"].extend(s["normal_deg"])
            row["iou"].extend(s["iou"])
            row["ms"].append(float(s["ms_per_image"]))
    print(f"perception {args.perception} on {args.data} (first {args.touches} touches)\n")
    print("| category | touches | depth MAE (um) | median normal error (deg) | mask IoU "
          "| ms/image |")
    print("|---|---|---|---|---|---|")
    keys = ("mae", "deg", "iou", "ms")
    everything = {k: sum((r[k] for r in rows.values()), []) for k in keys}
    for name, r in [*sorted(rows.items()), ("all", everything)]:
        print(f"| {name} | {len(r['iou'])} | {np.nanmean(r['mae']):.1f} | "
              f"{np.nanmedian(r['deg']):.2f} | {np.mean(r['iou']):.3f} | {np.mean(r['ms']):.1f} |")
    return 0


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
    t.add_argument("--steps", type=int, default=3000, help="U-Net optimiser steps")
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
    e.add_argument("--data", required=True, help="dataset written by `tactbench generate`")
    e.add_argument("--perception", default="unet", help="unet | mlp-poisson | KIND:PATH")
    e.add_argument("--touches", type=int, default=20, help="first touches of each object")
    e.set_defaults(func=_cmd_eval)
