"""Time one exact 2048-point EMD (and the whole metric evaluation) on realistic mesh pairs.

    python benchmarks/emd_speed.py [--points 2048] [--repeats 3] [--budget 0.5]

Pairs, all in the ground truth's normalised frame (procedural shapes of tactbench.shapes):
  resampled  the ground truth against itself (a perfect reconstruction: two independent samples)
  hull       the ground truth against its convex hull (a blob-like reconstruction)
  offset     the ground truth against a copy scaled by 0.9 and moved by 0.05 (a poor one)
Without the auction warm start (numba absent) the exact solver's time grows with how different
the two sets are (0.4 s to 2 s); with it every pair takes about 0.2-0.3 s. The budget applies to
the median over all pairs. Prints one line per pair and a summary; exit status is always 0.
"""

from __future__ import annotations

from tactbench.executor import pin_cpu_paths

pin_cpu_paths()  # before numpy and torch are imported, as the CLI does

import argparse
import statistics
import time

import numpy as np
import trimesh

from tactbench.eval import assignment
from tactbench.eval.metrics import MetricConfig, emd, evaluate_mesh, sample_surface
from tactbench.shapes import make_shape


def pairs() -> list[tuple[str, str, trimesh.Trimesh, trimesh.Trimesh]]:
    out = []
    for category in ("mug", "bottle", "camera"):
        gt = make_shape(category, 0)
        hull = gt.convex_hull
        poor = gt.copy()
        poor.apply_scale(0.9)
        poor.apply_translation([0.05, 0.0, 0.0])
        out += [(category, "resampled", gt, gt), (category, "hull", gt, hull),
                (category, "offset", gt, poor)]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=2048)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--budget", type=float, default=0.5, help="seconds per EMD (median)")
    args = ap.parse_args()
    emd_times, eval_times = [], []
    print(f"{'shape':8s} {'pair':10s} {'EMD':>8s} {'emd s':>7s} {'all metrics s':>14s}")
    for category, name, gt, pred in pairs():
        a = sample_surface(gt, args.points, 1)
        b = sample_surface(pred, args.points, 2)
        times = []
        for _ in range(args.repeats):
            t = time.perf_counter()
            value = emd(b, a)
            times.append(time.perf_counter() - t)
        t = time.perf_counter()
        evaluate_mesh(pred, gt, MetricConfig(n_points=args.points))
        eval_times.append(time.perf_counter() - t)
        emd_times.append(statistics.median(times))
        print(f"{category:8s} {name:10s} {value:8.4f} {emd_times[-1]:7.3f} {eval_times[-1]:14.3f}")
    med = statistics.median(emd_times)
    verdict = "within" if med <= args.budget else "OVER"
    print(f"EMD on {args.points} points: median {med:.3f} s, max {max(emd_times):.3f} s "
          f"({verdict} the {args.budget:g} s budget); full evaluation median "
          f"{statistics.median(eval_times):.3f} s")
    warm = "auction-price warm start (numba)" if assignment._auction_prices else "no warm start"
    print(f"numpy {np.__version__}; exact assignment: scipy linear_sum_assignment, {warm}")


if __name__ == "__main__":
    main()
