"""Simulation speed: per-touch milliseconds of each stage and the wall time of the ``ci`` set.

    python benchmarks/sim_speed.py [--jobs 2] [--touches 20]

Targets (issue "Simulator"): optics <= 3 ms per 240x320 frame; the whole per-touch pipeline
>= 50 touches/s in one process; the ``ci`` set with 20 touches per object in < 60 s on 2 cores.
"""

from __future__ import annotations

from tactbench.executor import pin_cpu_paths

pin_cpu_paths()  # before numpy and torch are imported, as the CLI does

import argparse
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from tactbench.contact import simulate_contacts
from tactbench.pipeline import GenerateConfig, generate
from tactbench.sensor.calibration import load_calibration
from tactbench.sensor.deformation import deform_gel
from tactbench.sensor.optics import render_tactile
from tactbench.sensor.presets import get_sensor
from tactbench.shapes import load_object_mesh, resolve_shapes


def _ms(fn, reps: int) -> float:
    fn()
    start = time.perf_counter()
    for _ in range(reps):
        fn()
    return (time.perf_counter() - start) / reps * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--touches", type=int, default=20)
    args = parser.parse_args()

    config = GenerateConfig()
    sensor = get_sensor(config.sensor)
    calib = load_calibration(config.calibration, sensor)
    specs = resolve_shapes("ci")
    print(f"sensor {sensor.name} {sensor.rows}x{sensor.cols}")
    print(f"{'object':<14}{'faces':>7}{'touches':>8}{'contact ms':>11}{'deform ms':>10}"
          f"{'optics ms':>10}{'touch/s':>9}")
    totals = []
    contact_cfg = replace(config.contact, touches=args.touches)
    for spec in specs:
        mesh, _ = load_object_mesh(spec)
        mesh.apply_scale(config.scale)
        start = time.perf_counter()
        contacts = simulate_contacts(mesh, np.zeros(3), sensor, contact_cfg, seed=0)
        k = len(contacts.pose)
        contact_ms = (time.perf_counter() - start) / k * 1e3
        h, d = contacts.height[0], float(contacts.press_depth[0])
        gel = deform_gel(h, d, config.deformation)
        rng = np.random.default_rng(0)
        deform_ms = _ms(lambda h=h, d=d: deform_gel(h, d, config.deformation), 20)
        optics_ms = _ms(lambda g=gel, r=rng: render_tactile(g, calib, sensor, config.optics, r), 20)
        per_touch = contact_ms + deform_ms + optics_ms
        totals.append((contact_ms, deform_ms, optics_ms))
        print(f"{spec.object_id:<14}{len(mesh.faces):>7}{k:>8}{contact_ms:>11.1f}{deform_ms:>10.2f}"
              f"{optics_ms:>10.2f}{1e3 / per_touch:>9.0f}")
    mean = np.mean(totals, axis=0)
    print(f"{'mean':<29}{mean[0]:>11.1f}{mean[1]:>10.2f}{mean[2]:>10.2f}"
          f"{1e3 / mean.sum():>9.0f}")

    with tempfile.TemporaryDirectory() as tmp:
        cfg = replace(config, contact=contact_cfg)
        start = time.perf_counter()
        generate(specs, cfg, Path(tmp) / "ci.h5", jobs=args.jobs, show_progress=False)
        wall = time.perf_counter() - start
    print(f"ci set, {args.touches} touches per object, --jobs {args.jobs}: {wall:.1f} s wall")


if __name__ == "__main__":
    main()
