"""The generalisation table: every method on open-v1 (objects no model here trained on) and,
optionally, on the same real meshes turned on their side.

    python benchmarks/open_world.py --out open_world --jobs 2 [--side] [--report-only]

Generates ``open-v1`` (40 touches stored, as CI does), evaluates hull, poisson, tactile-only,
touchsdf and touchanything at 20 touches (cpu-fast, resumable) and prints the mean EMD per
source (the four new procedural categories, the PyBullet meshes, the PyVista mesh) and
overall, then per category. ``--side`` also generates the real meshes ``SIDE`` with a wrong up
axis (the file's x axis taken as up: the object lies on its side) and prints each method's
EMD upright against on its side. Columns with no result yet print as n/a.
"""

from __future__ import annotations

from tactbench.executor import pin_cpu_paths

pin_cpu_paths()  # before numpy and torch are imported, as the CLI does

import argparse
import csv
from pathlib import Path

import numpy as np

from tactbench.cli import main as tactbench
from tactbench.eval.report import finished_emd
from tactbench.shapes import object_set
from tactbench.shapes.sets import open_meshes_manifest

METHODS = ("hull", "poisson", "tactile-only", "touchsdf", "touchanything")
SIDE = ("bunny", "duck", "nut", "torus")  # the nut and the torus are y-up, the others z-up


def _mesh_rows() -> dict[str, dict[str, str]]:
    """object id -> row of the shipped real-mesh manifest."""
    with open(open_meshes_manifest(), newline="") as f:
        return {r["object_id"]: r for r in csv.DictReader(f)}


def _sources() -> dict[str, str]:
    """object id -> source (procedural, or the package its mesh comes from)."""
    real = {oid: r["origin"].split()[0] for oid, r in _mesh_rows().items()}
    return {s.object_id: real.get(s.object_id, "procedural") for s in object_set("open-v1")}


def _table(title: str, groups: dict[str, list[str]], emd: dict[str, dict[str, float]]) -> None:
    print(f"\n{title}\n")
    print("| " + " | ".join(["", *METHODS]) + " |")
    print("|---" * (len(METHODS) + 1) + "|")
    for name, ids in groups.items():
        cells, complete = [], []
        for m in METHODS:
            vals = [emd[m][o] for o in ids if o in emd[m]]
            cells.append(f"{np.mean(vals):.4f}" + ("" if len(vals) == len(ids) else
                                                   f" ({len(vals)}/{len(ids)})") if vals else "n/a")
            complete.append(np.mean(vals) if len(vals) == len(ids) else np.inf)
        best = int(np.argmin(complete)) if np.isfinite(min(complete)) else -1  # complete only
        cells = [f"**{c}**" if i == best else c for i, c in enumerate(cells)]
        print(f"| {name} ({len(ids)}) | " + " | ".join(cells) + " |")


def _side_manifest(out: Path) -> Path:
    """A manifest of the SIDE meshes with their x axis taken as up (ids ``<id>-side``)."""
    rows = _mesh_rows()
    path = out / "side.csv"
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["path", "object_id", "category", "prompt", "up"])
        for oid in SIDE:
            r = rows[oid]
            w.writerow([open_meshes_manifest().parent / r["path"], f"{oid}-side", r["category"],
                        r["prompt"], "x"])
    return path


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="open_world")
    p.add_argument("--touches", default="20")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--side", action="store_true", help="also the real meshes on their side")
    p.add_argument("--report-only", action="store_true", help="print what is there, run nothing")
    args = p.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runs = [("open-v1", out / "open.h5")]
    if args.side:
        runs.append((str(_side_manifest(out)), out / "side.h5"))
    if not args.report_only:
        for shapes, data in runs:
            code = tactbench(["generate", "--shapes", shapes, "--touches", "40", "--jobs",
                              str(args.jobs), "--out", str(data), "--quiet"])
            code = code or tactbench(["eval", "--data", str(data), "--method", ",".join(METHODS),
                                      "--touches", args.touches, "--profile", "cpu-fast",
                                      "--jobs", str(args.jobs), "--out", str(out / "results"),
                                      "--quiet", "--no-figure"])
            if code:
                raise SystemExit(code)
    emd = {m: {o: e for o, (_, e) in finished_emd(out / "results", m, args.touches).items()}
           for m in METHODS}
    sources = _sources()
    groups = {s: [o for o, src in sources.items() if src == s]
              for s in dict.fromkeys(sources.values())}
    _table("open-v1, mean EMD per source (objects)", {**groups, "all": list(sources)}, emd)
    cats: dict[str, list[str]] = {}
    for spec in object_set("open-v1"):
        cats.setdefault(spec.category, []).append(spec.object_id)
    _table("open-v1, mean EMD per category (objects)", cats, emd)
    if args.side:
        pairs = {oid: [oid, f"{oid}-side"] for oid in SIDE}
        print("\nupright -> on its side (EMD)\n")
        print("| object | " + " | ".join(METHODS) + " |")
        print("|---" * (len(METHODS) + 1) + "|")
        for oid, (a, b) in pairs.items():
            cells = [f"{emd[m][a]:.4f} -> {emd[m][b]:.4f}" if a in emd[m] and b in emd[m]
                     else "n/a" for m in METHODS]
            print(f"| {oid} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
