"""Does the embedded prior help? touchanything vs tactile-only on 3 bench-v1 objects per category.

    python benchmarks/prior_helps.py --out prior_helps --jobs 2 [--per-category 3] [--touches 20]

Generates the first ``--per-category`` bench-v1 objects of each category (seeds 0, 1, 2; 40
touches stored), evaluates ``touchanything`` and ``tactile-only`` (cpu-fast) from the first
``--touches`` touches with ``tactbench eval`` (resumable), then prints mean EMD per category,
the overall mean, and per category whether touchanything is better by more than the spread
between seeds (the std of the per-object differences). Issue 15's bar: mean EMD at least 20 %
below tactile-only, better by more than the spread in all six categories. ``--report-only``
prints the table of an existing ``--out`` folder.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from tactbench.cli import main as tactbench
from tactbench.eval.report import finished_emd
from tactbench.shapes import CATEGORIES

METHODS = ("touchanything", "tactile-only")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="prior_helps")
    p.add_argument("--per-category", type=int, default=3)
    p.add_argument("--touches", default="20")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--report-only", action="store_true", help="print the table of --out")
    args = p.parse_args()
    out = Path(args.out)
    if args.report_only:
        report(out / "results", args.touches)
        return
    data = out / "bench.h5"
    code = tactbench(["generate", "--shapes", ",".join(CATEGORIES), "--per-category",
                      str(args.per_category), "--touches", "40", "--jobs", str(args.jobs),
                      "--out", str(data), "--quiet"])
    code = code or tactbench(["eval", "--data", str(data), "--method", ",".join(METHODS),
                              "--touches", args.touches, "--profile", "cpu-fast", "--jobs",
                              str(args.jobs), "--out", str(out / "results"), "--quiet"])
    if code:
        raise SystemExit(code)
    report(out / "results", args.touches)


def paired_emd(results: Path, touches: str) -> dict[str, dict[str, tuple[float, float]]]:
    """{category: {object: (touchanything EMD, tactile-only EMD)}} of the objects both scored."""
    a, b = (finished_emd(results, m, touches) for m in METHODS)
    out: dict[str, dict[str, tuple[float, float]]] = {}
    for o in sorted(set(a) & set(b)):
        out.setdefault(a[o][0], {})[o] = (a[o][1], b[o][1])
    return out


def report(results: Path, touches: str) -> None:
    """Print issue 15's table: per category the two means, touchanything's change and the
    spread between seeds (std of the per-object differences), and whether the bar is met."""
    pairs = paired_emd(results, touches)
    print("\n| category | touchanything | tactile-only | change | spread (std of differences) "
          "| better by more than the spread |\n|---|---|---|---|---|---|")
    clear, every = 0, []
    for c in CATEGORIES:
        if c not in pairs:
            continue
        a, b = (np.array([v[i] for v in pairs[c].values()]) for i in (0, 1))
        spread = float(np.std(a - b, ddof=1)) if len(a) > 1 else float("nan")
        ok = b.mean() - a.mean() > spread
        clear += ok
        every += list(zip(a, b, strict=True))
        print(f"| {c} ({len(a)}) | {a.mean():.4f} | {b.mean():.4f} | "
              f"{100 * (a.mean() / b.mean() - 1):+.1f} % | {spread:.4f} | "
              f"{'yes' if ok else 'no'} |")
    a, b = (np.array([v[i] for v in every]) for i in (0, 1))
    print(f"| all ({len(a)}) | {a.mean():.4f} | {b.mean():.4f} | "
          f"{100 * (a.mean() / b.mean() - 1):+.1f} % | | {int((a < b).sum())} of {len(a)} "
          f"objects better |")
    print(f"\nbar (issue 15): mean EMD at least 20 % below tactile-only "
          f"({'met' if a.mean() <= 0.8 * b.mean() else 'not met'}); better by more than the "
          f"spread in {clear} of {len(pairs)} categories")


if __name__ == "__main__":
    main()
