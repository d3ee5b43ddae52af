"""Does stage 2 help? touchanything's stage-1 and final (stage-2) meshes on bench-v1 seeds 0-2.

    python benchmarks/stage2_helps.py --out stage2_helps --jobs 2 [--per-category 3]
        [--touches 20] [--report-only]

Generates the first ``--per-category`` bench-v1 objects of each category (40 touches stored),
evaluates ``touchanything`` (cpu-fast) with ``tactbench eval --stage-meshes`` (resumable), then
prints per category: mean EMD of stage 1 and of stage 2, and the error at the touches of each
(the median over all contact pixels of the K touches of the distance from the true contact
point to the mesh, and of the angle between its normal and the closest face's; the mean of
those medians over the category's objects), and the stage-2 seconds per object. Issue 17's bar:
stage 2 does not worsen the mean EMD, lowers both touch errors, adds at most 60 s per object.
Also writes ``stage2.png``: ground truth, stage 1 and stage 2 of one object per category.
``--report-only`` skips generate and eval (an existing ``--out`` folder).
"""

from __future__ import annotations

from tactbench.executor import pin_cpu_paths

pin_cpu_paths()  # before numpy and torch are imported, as the CLI does

import argparse
import json
from pathlib import Path

import numpy as np
import trimesh

from reconstruct.observations import TactileObservations
from tactbench.cli import main as tactbench
from tactbench.dataset import open_dataset
from tactbench.eval.figures import Panel, figure
from tactbench.eval.metrics import normalisation, to_normalised, touch_surface_error
from tactbench.shapes import CATEGORIES


def object_rows(data: Path, folder: Path, touches: int) -> list[dict]:
    """One dict per evaluated object: category, EMD and touch errors of both stages, seconds."""
    rows = []
    with open_dataset(data) as ds:
        for path in sorted(folder.glob("*.json")):
            r = json.loads(path.read_text())
            first = path.with_suffix(".stage1.ply")
            if r["status"] != "ok" or not first.exists() or r["object_id"] not in ds:
                continue
            rec = ds.read(r["object_id"], touches)
            obs = TactileObservations.from_touches(rec.touches, ds.sensor)  # the true contact
            err = [touch_surface_error(trimesh.load(p, process=False), obs.points,
                                       obs.point_normals)
                   for p in (first, path.with_suffix(".ply"))]
            rows.append({"category": r["category"], "object": r["object_id"],
                         "emd": (r["stage_metrics"]["stage1"]["emd"], r["metrics"]["emd"]),
                         "dist": (err[0][0], err[1][0]), "angle": (err[0][1], err[1][1]),
                         "seconds": (r["stages"]["stage1"]["seconds_fit"],
                                     r["stages"]["stage2"]["seconds"])})
    return rows


def report(rows: list[dict]) -> None:
    """Print the per-category table and the overall line."""
    print("| category | EMD stage 1 | EMD stage 2 | touch dist um 1 -> 2 | touch angle deg 1 -> 2 "
          "| stage 2 s |\n|---|---|---|---|---|---|")
    groups = [(c, [r for r in rows if r["category"] == c]) for c in CATEGORIES]
    for label, group in [*groups, ("all", rows)]:
        if not group:
            continue
        m = {k: np.mean([r[k] for r in group], axis=0) for k in ("emd", "dist", "angle",
                                                                  "seconds")}
        print(f"| {label} ({len(group)}) | {m['emd'][0]:.4f} | {m['emd'][1]:.4f} | "
              f"{1e6 * m['dist'][0]:.1f} -> {1e6 * m['dist'][1]:.1f} | {m['angle'][0]:.2f} -> "
              f"{m['angle'][1]:.2f} | {m['seconds'][1]:.1f} (max "
              f"{max(r['seconds'][1] for r in group):.1f}) |")
    better = sum(r["emd"][1] < r["emd"][0] for r in rows)
    print(f"\nstage 2 lowers the EMD of {better} of {len(rows)} objects, the touch distance of "
          f"{sum(r['dist'][1] < r['dist'][0] for r in rows)} and the touch angle of "
          f"{sum(r['angle'][1] < r['angle'][0] for r in rows)}")


def stage_panels(gt: trimesh.Trimesh, meshes: list[tuple[str, trimesh.Trimesh]]) -> list[Panel]:
    """Figure panels of the ground truth and each (title, world mesh), in its normalised frame."""
    centre, scale = normalisation(gt)
    return [Panel("ground truth", to_normalised(gt, centre, scale), is_gt=True),
            *(Panel(title, to_normalised(m, centre, scale)) for title, m in meshes)]


def write_figure(data: Path, folder: Path, png: Path) -> None:
    """Ground truth, stage 1 and stage 2 of the first evaluated object of each category."""
    rows = []
    with open_dataset(data) as ds:
        for c in CATEGORIES:
            done = sorted(p for p in folder.glob(f"{c}-*.stage1.ply"))
            if not done:
                continue
            oid = done[0].name.split(".")[0]
            meshes = [(title, trimesh.load(path, process=False))
                      for title, path in (("stage 1", done[0]), ("stage 2", folder / f"{oid}.ply"))]
            rows.append((oid, stage_panels(ds.read(oid, 0).mesh_world(), meshes)))
    print(f"figure: {figure(rows, png)}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="stage2_helps")
    p.add_argument("--per-category", type=int, default=3)
    p.add_argument("--touches", type=int, default=20)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--report-only", action="store_true")
    args = p.parse_args()
    out = Path(args.out)
    data = out / "bench.h5"
    if not args.report_only:
        code = tactbench(["generate", "--shapes", ",".join(CATEGORIES), "--per-category",
                          str(args.per_category), "--touches", "40", "--jobs", str(args.jobs),
                          "--out", str(data), "--quiet"])
        code = code or tactbench(["eval", "--data", str(data), "--method", "touchanything",
                                  "--touches", str(args.touches), "--profile", "cpu-fast",
                                  "--jobs", str(args.jobs), "--stage-meshes", "--no-figure",
                                  "--out", str(out / "results"), "--quiet"])
        if code:
            raise SystemExit(code)
    folder = out / "results" / "touchanything" / f"t{args.touches}"
    report(object_rows(data, folder, args.touches))
    write_figure(data, folder, out / "stage2.png")


if __name__ == "__main__":
    main()
