"""Does the embedded prior help? touchanything vs tactile-only on 3 bench-v1 objects per category.

    python benchmarks/prior_helps.py --out prior_helps --jobs 2 [--per-category 3] [--touches 20]

Generates the first ``--per-category`` bench-v1 objects of each category (seeds 0, 1, 2; 40
touches stored), evaluates ``touchanything`` and ``tactile-only`` (cpu-fast) from the first
``--touches`` touches with ``tactbench eval`` (resumable), then prints mean EMD per category,
the overall mean, and per category whether touchanything is better by more than the spread
between seeds (the std of the per-object differences). Issue 15's bar: mean EMD at least 20 %
below tactile-only, better by more than the spread in all six categories. ``--report-only``
prints the table of an existing ``--out`` folder. ``--no-prior`` also evaluates the same
``touchanything`` pipeline without the prior (``--guidance none``: the same 700 stage-1 steps
and stage 2, no SDS) into ``<out>/results-no-prior`` and compares with it: what the prior
itself adds, apart from the longer fit and stage 2.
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

METHODS = ("touchanything", "tactile-only")
NO_PRIOR = "results-no-prior"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="prior_helps")
    p.add_argument("--per-category", type=int, default=3)
    p.add_argument("--touches", default="20")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--no-prior", action="store_true",
                   help="also run touchanything without the prior (--guidance none)")
    p.add_argument("--report-only", action="store_true", help="print the table of --out")
    args = p.parse_args()
    out = Path(args.out)
    if not args.report_only:
        evaluate(out, args.per_category, args.touches, args.jobs, args.no_prior)
    report(out, args.touches)


def evaluate(out: Path, per_category: int, touches: str, jobs: int, no_prior: bool) -> None:
    """Generate the objects and run the evaluations (each resumes where it stopped)."""
    data = out / "bench.h5"
    common = ["--touches", touches, "--profile", "cpu-fast", "--jobs", str(jobs), "--quiet"]
    code = tactbench(["generate", "--shapes", ",".join(CATEGORIES), "--per-category",
                      str(per_category), "--touches", "40", "--jobs", str(jobs),
                      "--out", str(data), "--quiet"])
    code = code or tactbench(["eval", "--data", str(data), "--method", ",".join(METHODS),
                              "--out", str(out / "results"), *common])
    if no_prior:
        code = code or tactbench(["eval", "--data", str(data), "--method", METHODS[0],
                                  "--guidance", "none", "--out", str(out / NO_PRIOR), *common])
    if code:
        raise SystemExit(code)


def paired_emd(a: dict[str, tuple[str, float]], b: dict[str, tuple[str, float]]
               ) -> dict[str, dict[str, tuple[float, float]]]:
    """{category: {object: (EMD in a, EMD in b)}} of the objects both scored (``finished_emd``
    dicts)."""
    out: dict[str, dict[str, tuple[float, float]]] = {}
    for o in sorted(set(a) & set(b)):
        out.setdefault(a[o][0], {})[o] = (a[o][1], b[o][1])
    return out


def report(out: Path, touches: str) -> None:
    """Print issue 15's table (touchanything against tactile-only) and whether the bar is met;
    then, where ``--no-prior`` ran, touchanything against the same pipeline without the prior."""
    ta = finished_emd(out / "results", METHODS[0], touches)
    a, b, clear, n = compare(ta, finished_emd(out / "results", METHODS[1], touches),
                             METHODS[1])
    print(f"\nbar (issue 15): mean EMD at least 20 % below tactile-only "
          f"({'met' if a.mean() <= 0.8 * b.mean() else 'not met'}); better by more than the "
          f"spread in {clear} of {n} categories")
    if (out / NO_PRIOR).is_dir():
        compare(ta, finished_emd(out / NO_PRIOR, METHODS[0], touches), "no prior")


def compare(a_emd: dict, b_emd: dict, name: str) -> tuple[np.ndarray, np.ndarray, int, int]:
    """Print per category touchanything's and ``name``'s means, the change and the spread
    between seeds (std of the per-object differences); return both columns' EMDs, the
    categories better by more than the spread and the categories compared."""
    pairs = paired_emd(a_emd, b_emd)
    print(f"\n| category | touchanything | {name} | change | spread (std of differences) "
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
    return a, b, clear, len(pairs)


if __name__ == "__main__":
    main()
