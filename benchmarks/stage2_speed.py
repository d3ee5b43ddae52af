"""Time stage 2 (DMTet) on the CPU and show what it changes: per object, the stage-2 set-up,
milliseconds per step and seconds in all; EMD and the error at the touches of stage 1 and of
stage 2; a figure of the ground truth, stage 1 and stage 2 side by side.

    tactbench generate --shapes ci --touches 40 --out /tmp/ci40.h5
    python benchmarks/stage2_speed.py --data /tmp/ci40.h5 [--objects bottle-0000,mug-0000]
        [--touches 20] [--threads 1] [--stage1 touchanything|tactile-only] [--out DIR]

``--stage1 touchanything`` (default) runs touchanything's cpu-fast stage 1 (with its SDS,
~4 min per object) as ``tactbench eval`` does; ``tactile-only`` starts stage 2 from
tactile-only's fit instead (a minute), for a quick look. Stage 2 always takes the cpu-fast
profile with the embedded prior's guidance. Error at the touches: the median distance from
the true contact points (the simulator's, all contact pixels of the K touches) to the mesh and
the median angle between their normals and the closest face's. Target (issue 17): stage 2 at
most 60 s per object on one core; state the machine's load with the numbers.
"""

from __future__ import annotations

from tactbench.executor import pin_cpu_paths

pin_cpu_paths()  # before numpy and torch are imported, as the CLI does

import argparse
import os
import sys
from pathlib import Path

from stage2_helps import stage_panels

from reconstruct.methods.touchanything import TouchAnythingConfig, TouchAnythingMethod
from reconstruct.observations import TactileObservations
from reconstruct.stage1 import Guided, Stage1Config, run_stage1
from reconstruct.stage2 import Stage2Config, run_stage2
from reconstruct.threads import TORCH_THREADS_ENV
from tactbench.dataset import open_dataset
from tactbench.eval.figures import figure
from tactbench.eval.metrics import MetricConfig, evaluate_mesh, touch_surface_error
from tactbench.seeding import object_seed


def run_object(obs: TactileObservations, prompt: str, seed: int, stage1: str, threads: int):
    """(stage-1 mesh, stage-2 mesh, stage-2 record) of one object."""
    ta = TouchAnythingConfig()
    guided = Guided(TouchAnythingMethod().guidance_for(ta), prompt, ta.guidance)
    s1 = Stage1Config.profile("cpu-fast") if stage1 == "tactile-only" else ta.stage1
    first, fit = run_stage1(obs, s1, seed, guided if stage1 == "touchanything" else None)
    final = run_stage2(obs, fit, first, Stage2Config.profile("cpu-fast"), seed, threads,
                       s1.bound_margin, guided)
    return first, final, final.metadata["stage2"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help="dataset of `tactbench generate`")
    ap.add_argument("--objects", default="bottle-0000,camera-0000,mug-0000")
    ap.add_argument("--touches", type=int, default=20)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--stage1", default="touchanything", choices=("touchanything",
                                                                   "tactile-only"))
    ap.add_argument("--out", default="stage2_speed", help="folder of the figure")
    args = ap.parse_args()
    if not os.path.exists(args.data):
        print(f"{args.data} not found; make it with: tactbench generate --shapes ci --touches 40 "
              f"--out {args.data}", file=sys.stderr)
        return 1
    os.environ[TORCH_THREADS_ENV] = str(args.threads)
    steps = Stage2Config.profile("cpu-fast").steps
    print(f"stage 2 cpu-fast ({steps} steps) after {args.stage1}'s stage 1, {args.touches} "
          f"touches, {args.threads} torch thread(s); load average {os.getloadavg()[0]:.2f}")
    print("| object | set-up s | ms/step | stage 2 s | EMD s1 | EMD s2 | touch dist um s1 -> s2 "
          "| touch angle deg s1 -> s2 |\n|---|---|---|---|---|---|---|---|")
    rows = []
    with open_dataset(args.data) as ds:
        for oid in args.objects.split(","):
            rec = ds.read(oid, args.touches)
            obs = TactileObservations.from_touches(rec.touches, ds.sensor)
            first, final, info = run_object(obs, rec.prompt, object_seed(0, oid), args.stage1,
                                            args.threads)
            gt = rec.mesh_world()
            emd = [evaluate_mesh(m, gt, MetricConfig()).emd for m in (first, final)]
            err = [touch_surface_error(m, obs.points, obs.point_normals) for m in (first, final)]
            per_step = 1000 * (info["seconds"] - info["seconds_init"]) / max(info["steps"], 1)
            print(f"| {oid} | {info['seconds_init']:.1f} | {per_step:.0f} | {info['seconds']:.1f}"
                  f" | {emd[0]:.4f} | {emd[1]:.4f} | {1e6 * err[0][0]:.1f} -> "
                  f"{1e6 * err[1][0]:.1f} | {err[0][1]:.2f} -> {err[1][1]:.2f} |", flush=True)
            rows.append((oid, stage_panels(gt, [(f"stage 1 {emd[0]:.4f}", first),
                                                (f"stage 2 {emd[1]:.4f}", final)])))
    png = figure(rows, Path(args.out) / f"stage2_{args.stage1}.png")
    print(f"figure: {png}; load average {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
