"""Does perception from the tactile images keep the shape? EMD with the oracle vs learned
perception, on 3 bench-v1 objects per category at 20 touches.

    python benchmarks/perception_emd.py --out perception_emd --jobs 2 \\
        [--methods tactile-only,touchanything] [--perceptions unet,mlp-poisson]

Generates the first ``--per-category`` bench-v1 objects of each category (seeds 0-2, 40
touches stored, schema v2 with the no-contact frames), evaluates every method with the oracle
and with every learned perception (``tactbench eval --perception``, cpu-fast, resumable), then
prints the mean EMD per category and overall, and each perception's change against the oracle.
Issue 12's bar: within 10 % of the oracle's mean EMD for tactile-only and touchanything.
Columns with no result yet (an unfinished run) print as n/a.
"""

from __future__ import annotations

from tactbench.executor import pin_cpu_paths

pin_cpu_paths()  # before numpy and torch are imported, as the CLI does

import argparse
from pathlib import Path

import numpy as np

from tactbench.cli import main as tactbench
from tactbench.eval.report import finished_emd
from tactbench.shapes import CATEGORIES


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="perception_emd")
    p.add_argument("--per-category", type=int, default=3)
    p.add_argument("--touches", default="20")
    p.add_argument("--methods", default="tactile-only,touchanything")
    p.add_argument("--perceptions", default="unet,mlp-poisson")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--report-only", action="store_true", help="print what is there, run nothing")
    args = p.parse_args()
    out = Path(args.out)
    data = out / "bench.h5"
    perceptions = ["oracle", *args.perceptions.split(",")]
    if not args.report_only:
        code = tactbench(["generate", "--shapes", ",".join(CATEGORIES), "--per-category",
                          str(args.per_category), "--touches", "40", "--jobs", str(args.jobs),
                          "--out", str(data), "--quiet"])
        for perception in perceptions:
            code = code or tactbench(["eval", "--data", str(data), "--method", args.methods,
                                      "--perception", perception, "--touches", args.touches,
                                      "--profile", "cpu-fast", "--jobs", str(args.jobs),
                                      "--out", str(out / "results"), "--quiet", "--no-figure"])
        if code:
            raise SystemExit(code)
    for method in args.methods.split(","):
        cols = [method if q == "oracle" else f"{method}@{q}" for q in perceptions]
        emd = {c: finished_emd(out / "results", c, args.touches) for c in cols}
        print(f"\n{method}, mean EMD over the objects (n = objects scored)\n")
        print("| category | " + " | ".join(cols) + " |")
        print("|---" * (len(cols) + 1) + "|")
        for cat in [*CATEGORIES, "all"]:
            cells = []
            for c in cols:
                vals = [e for k, e in emd[c].values() if cat in ("all", k)]
                cells.append(f"{np.mean(vals):.4f} (n={len(vals)})" if vals else "n/a")
            print(f"| {cat} | " + " | ".join(cells) + " |")
        for c in cols[1:]:
            both = sorted(set(emd[cols[0]]) & set(emd[c]))
            if both:
                a = np.mean([emd[cols[0]][o][1] for o in both])
                b = np.mean([emd[c][o][1] for o in both])
                print(f"\n{c}: {100 * (b / a - 1):+.1f} % mean EMD against the oracle "
                      f"({a:.4f} -> {b:.4f} on the {len(both)} objects scored by both)")


if __name__ == "__main__":
    main()
