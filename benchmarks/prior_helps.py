"""Does the embedded prior help? touchanything vs tactile-only on 3 bench-v1 objects per category.

    python benchmarks/prior_helps.py --out prior_helps --jobs 2 [--per-category 3] [--touches 20]

Generates the first ``--per-category`` bench-v1 objects of each category (seeds 0, 1, 2; 40
touches stored), evaluates ``touchanything`` and ``tactile-only`` (cpu-fast) from the first
``--touches`` touches with ``tactbench eval`` (resumable), then prints mean EMD per category,
the overall mean and in how many categories touchanything wins. Issue 5's bar: it wins overall
and in at least 5 of the 6 categories.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from tactbench.cli import main as tactbench
from tactbench.shapes import CATEGORIES

METHODS = ("touchanything", "tactile-only")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="prior_helps")
    p.add_argument("--per-category", type=int, default=3)
    p.add_argument("--touches", default="20")
    p.add_argument("--jobs", type=int, default=2)
    args = p.parse_args()
    out = Path(args.out)
    data = out / "bench.h5"
    code = tactbench(["generate", "--shapes", ",".join(CATEGORIES), "--per-category",
                      str(args.per_category), "--touches", "40", "--jobs", str(args.jobs),
                      "--out", str(data), "--quiet"])
    code = code or tactbench(["eval", "--data", str(data), "--method", ",".join(METHODS),
                              "--touches", args.touches, "--profile", "cpu-fast", "--jobs",
                              str(args.jobs), "--out", str(out / "results"), "--quiet"])
    if code:
        raise SystemExit(code)
    emd: dict[tuple[str, str], list[float]] = {}
    for m in METHODS:
        for f in sorted((out / "results" / m / f"t{args.touches}").glob("*.json")):
            r = json.loads(f.read_text())
            if r["status"] == "ok":
                emd.setdefault((m, r["category"]), []).append(r["metrics"]["emd"])
    print("\n| category | touchanything | tactile-only | winner |\n|---|---|---|---|")
    wins = 0
    for c in CATEGORIES:
        a, b = np.mean(emd[(METHODS[0], c)]), np.mean(emd[(METHODS[1], c)])
        wins += a < b
        print(f"| {c} | {a:.4f} | {b:.4f} | {METHODS[0] if a < b else METHODS[1]} |")
    overall = [float(np.mean(sum((emd[(m, c)] for c in CATEGORIES), []))) for m in METHODS]
    print(f"| all | {overall[0]:.4f} | {overall[1]:.4f} | "
          f"{METHODS[0] if overall[0] < overall[1] else METHODS[1]} |")
    print(f"\ntouchanything wins in {wins} of {len(CATEGORIES)} categories")


if __name__ == "__main__":
    main()
