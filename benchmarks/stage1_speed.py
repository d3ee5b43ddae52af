"""Time stage 1 on the CPU: seconds per step (tactile only; + guidance) and per object.

    tactbench generate --shapes ci --touches 40 --out /tmp/ci40.h5
    python benchmarks/stage1_speed.py --data /tmp/ci40.h5 [--object bottle-0000] [--touches 20]
        [--threads 1] [--steps 30] [--cases step,guided,prior,object,touchanything]
        [--prior-weights PRIOR.pt] [--cold]

Cases (cpu-fast profile of ``tactile-only`` / ``touchanything``, 20 touches of GelSight Mini
240x320 images, one torch thread unless --threads):
  step    seconds per stage-1 step, tactile only (median over --steps steps after 5 warm-up
          steps, with all hash levels of the profile unlocked as at the end of a fit)
  guided  the same plus 4 orbit views rendered at 64x64 (render_normal_maps) and SDS with a
          tiny random Stable Diffusion (8/16-channel UNet and VAE, 16x16 latents at 64x64
          input, no download): the render and the gradient plumbing, not a real SD's cost
  prior   the same with the embedded prior (4 views at 32x32, what ``touchanything`` runs)
  object  seconds per object of ``tactile-only`` cpu-fast (fit + marching cubes), 1 run, and
          the fit's mean seconds per step (hash levels as scheduled: 5 of 8 by step 500)
  touchanything  seconds per object of ``touchanything`` cpu-fast with the embedded prior
          (stage 1 with its guided steps, marching cubes, stage 2), 1 run
Targets (issue 31): tactile-only at most 12 s and touchanything at most 40 s per object, one
torch thread, on a quiet core. State the machine's load with the numbers.

The object cases time an object as ``tactbench eval``'s workers meet it: after a short untimed
run of the same method (4 steps, 2 of them guided, 2 stage-2 steps) has paid what only a
process's first object pays (torch imports ``torch._dynamo`` when the first optimiser is built;
numba loads its cached kernels: together about 0.4 s for tactile-only). ``--cold`` times the
first object of a fresh process instead.
"""

from __future__ import annotations

from tactbench.executor import pin_cpu_paths

pin_cpu_paths()  # before numpy and torch are imported, as the CLI does

import argparse
import dataclasses
import os
import statistics
import sys
import time

from reconstruct.guidance import GuidanceConfig, ViewConfig, build_guidance
from reconstruct.methods.tactile_only import TactileOnlyConfig, TactileOnlyMethod
from reconstruct.methods.touchanything import TouchAnythingConfig, TouchAnythingMethod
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
    ap.add_argument("--cases", default="step,guided,prior,object,touchanything")
    ap.add_argument("--cold", action="store_true",
                    help="time the object cases without the untimed warm-up run")
    ap.add_argument("--prior-weights", default=None,
                    help="prior.pt for the prior and touchanything cases (default: the shipped)")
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
        if "prior" in cases:
            guidance = dataclasses.replace(TouchAnythingConfig().guidance, start=0,
                                           prior_weights=args.prior_weights)
            guided = Guided(build_guidance(guidance), rec.prompt, guidance)
            t = step_times(obs, guided, fast, max(args.steps // 3, 5))
            print(f"prior   + {guidance.views.count} views {guidance.views.size}x"
                  f"{guidance.views.size} + SDS (embedded prior): {statistics.median(t):.3f} "
                  f"s/step (min {min(t):.3f}, {len(t)} steps)")
        if not args.cold and {"object", "touchanything"} & set(cases):
            warm_up(obs, rec.prompt, args.prior_weights, "touchanything" in cases)
        if "object" in cases:
            time_tactile_only(obs, rec.prompt)
        if "touchanything" in cases:
            time_touchanything(obs, rec.prompt, args.prior_weights)
    return 0


def warm_up(obs: TactileObservations, prompt: str, weights: str | None, guided: bool) -> None:
    """A 4-step run of the timed method(s), untimed: a process's one-time costs."""
    R = dataclasses.replace
    base = TactileOnlyConfig.profile("cpu-fast").stage1
    short = R(base, init=R(base.init, steps=2), optimiser=R(base.optimiser, steps=4))
    TactileOnlyMethod().reconstruct(obs, prompt, 0, TactileOnlyConfig(stage1=short))
    if guided:
        cfg = TouchAnythingConfig()
        cfg = R(cfg, stage1=R(cfg.stage1, init=R(cfg.stage1.init, steps=2),
                              optimiser=R(cfg.stage1.optimiser, steps=4)),
                guidance=R(cfg.guidance, start=2, prior_weights=weights),
                stage2=R(cfg.stage2, steps=2))
        TouchAnythingMethod().reconstruct(obs, prompt, 0, cfg)


def time_tactile_only(obs: TactileObservations, prompt: str) -> None:
    """Print one cpu-fast ``tactile-only`` object's seconds (fit, per step, meshing)."""
    start = time.perf_counter()
    mesh = TactileOnlyMethod().reconstruct(obs, prompt, 0, TactileOnlyConfig.profile("cpu-fast"))
    total = time.perf_counter() - start
    cfg = TactileOnlyConfig.profile("cpu-fast").stage1
    fit = mesh.metadata["stage1"]["seconds_fit"]
    print(f"object  tactile-only cpu-fast: {total:.1f} s (target 12 s; {len(mesh.faces)} "
          f"faces; fit {fit:.1f} s = {fit / (cfg.init.steps + cfg.optimiser.steps):.3f} s/step "
          f"over {cfg.init.steps} hull + {cfg.optimiser.steps} steps, levels as scheduled; "
          f"meshing {total - fit:.1f} s); load average {os.getloadavg()[0]:.2f}")


def time_touchanything(obs: TactileObservations, prompt: str, weights: str | None) -> None:
    """Print one cpu-fast ``touchanything`` object's seconds (stage 1, stage 2, total) with the
    prior ``weights`` (None: the shipped one)."""
    cfg = TouchAnythingConfig()
    cfg = dataclasses.replace(cfg, guidance=dataclasses.replace(cfg.guidance,
                                                                prior_weights=weights))
    start = time.perf_counter()
    mesh = TouchAnythingMethod().reconstruct(obs, prompt, 0, cfg)
    total = time.perf_counter() - start
    s1 = mesh.metadata["stage1"]["seconds_fit"]
    s2 = mesh.metadata.get("stage2", {}).get("seconds", 0.0)
    print(f"object  touchanything cpu-fast: {total:.1f} s (target 40 s; stage-1 fit {s1:.1f} s, "
          f"stage 2 {s2:.1f} s, the rest meshing); load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    raise SystemExit(main())
