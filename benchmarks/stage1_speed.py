"""Time stage 1 on the CPU: seconds per step (tactile only; + guidance) and per object.

    tactbench generate --shapes ci --touches 40 --out /tmp/ci40.h5
    python benchmarks/stage1_speed.py --data /tmp/ci40.h5 [--object bottle-0000] [--touches 20]
        [--threads 1] [--steps 30] [--cases step,guided,object]

Cases (cpu-fast profile of ``tactile-only`` / ``touchanything``, 20 touches of GelSight Mini
240x320 images, one torch thread unless --threads):
  step    seconds per stage-1 step, tactile only (median over --steps steps after 5 warm-up
          steps, with all hash levels of the profile unlocked as at the end of a fit)
  guided  the same plus 4 orbit views rendered at 64x64 (render_normal_maps) and SDS with a
          tiny random Stable Diffusion (8/16-channel UNet and VAE, 16x16 latents at 64x64
          input, no download): the render and the gradient plumbing, not a real SD's cost
  object  seconds per object of ``tactile-only`` cpu-fast (fit + marching cubes), 1 run, and
          the fit's mean seconds per step (hash levels as scheduled: 5 of 8 by step 500)
Target (issue 4): at most 90 s per object on 2 cores. State the machine's load with the numbers.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import sys
import time

from reconstruct.guidance import GuidanceConfig, ViewConfig
from reconstruct.methods.tactile_only import TactileOnlyConfig, TactileOnlyMethod
from reconstruct.observations import TactileObservations
from reconstruct.stage1 import Guided, Stage1Config, fit_stage1
from reconstruct.threads import TORCH_THREADS_ENV, torch_threads
from tactbench.dataset import open_dataset


def tiny_sd():
    """Tiny random SD components at 32x32 (reconstruct.guidance.tiny_sd; timing only)."""
    from reconstruct.guidance import SDSConfig, StableDiffusionGuidance
    from reconstruct.guidance.tiny_sd import tiny_sd_components

    return StableDiffusionGuidance(components=tiny_sd_components(32),
                                   config=SDSConfig.preset("cpu-fast"),
                                   resolution=32, device="cpu")


def step_times(obs: TactileObservations, guided: Guided | None, cfg: Stage1Config, steps: int
               ) -> list[float]:
    """Per-step seconds of ``steps`` steps after 5 warm-up steps (all levels unlocked)."""
    R = dataclasses.replace
    grid = R(cfg.field.grid, start_level=cfg.field.grid.levels, update_start=0, update_every=1)
    cfg = R(cfg, field=R(cfg.field, grid=grid), optimiser=R(cfg.optimiser, steps=steps + 5),
            init=R(cfg.init, steps=0), log_every=1)
    hist = fit_stage1(obs, cfg, 0, guided).history
    t = [h["seconds"] for h in hist if h.get("step", -1) >= 0]
    return [b - a for a, b in zip(t[:-1], t[1:], strict=True)][5:]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help="dataset of `tactbench generate`")
    ap.add_argument("--object", default="bottle-0000")
    ap.add_argument("--touches", type=int, default=20)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--cases", default="step,guided,object")
    args = ap.parse_args()
    if not os.path.exists(args.data):
        print(f"{args.data} not found; make it with: tactbench generate --shapes ci --touches 40 "
              f"--out {args.data}", file=sys.stderr)
        return 1
    with open_dataset(args.data) as ds:
        rec = ds.read(args.object, args.touches)
        obs = TactileObservations.from_touches(rec.touches, ds.sensor)
    cases = args.cases.split(",")
    os.environ[TORCH_THREADS_ENV] = str(args.threads)
    print(f"{args.object}: {len(obs)} touches, {len(obs.points)} contact pixels; "
          f"{args.threads} torch thread(s); load average {os.getloadavg()[0]:.2f}")
    fast = Stage1Config.profile("cpu-fast")
    with torch_threads(args.threads):
        if "step" in cases:
            t = step_times(obs, None, fast, args.steps)
            print(f"step    tactile only: {statistics.median(t):.3f} s/step "
                  f"(min {min(t):.3f}, {len(t)} steps)")
        if "guided" in cases:
            guidance = GuidanceConfig(backend="sd", start=0, views=ViewConfig(count=4, size=64))
            t = step_times(obs, Guided(tiny_sd(), "a bottle", guidance), fast,
                           max(args.steps // 3, 5))
            print(f"guided  + 4 views 64x64 normal maps + SDS (tiny SD): "
                  f"{statistics.median(t):.3f} s/step (min {min(t):.3f}, {len(t)} steps)")
    if "object" in cases:
        start = time.perf_counter()
        mesh = TactileOnlyMethod().reconstruct(obs, rec.prompt, 0,
                                               TactileOnlyConfig.profile("cpu-fast"))
        cfg = TactileOnlyConfig.profile("cpu-fast").stage1
        fit = mesh.metadata["stage1"]["seconds_fit"]
        print(f"object  tactile-only cpu-fast: {time.perf_counter() - start:.1f} s "
              f"({len(mesh.faces)} faces; fit {fit:.1f} s = "
              f"{fit / (cfg.init.steps + cfg.optimiser.steps):.3f} s/step over {cfg.init.steps} "
              f"hull + {cfg.optimiser.steps} steps, levels as scheduled); load average "
              f"{os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
