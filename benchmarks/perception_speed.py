"""Milliseconds per 240x320 image of each learned perception on one torch thread.

    python benchmarks/perception_speed.py [--images 40]

Times the shipped GelSight Mini weights on simulated touches of three ci objects (the
network or MLP + Poisson on the gel grid, then the virtual camera's view), after one warm-up
batch. Run it on a quiet core: the figure is what one core gives.
"""

from __future__ import annotations

from tactbench.executor import pin_cpu_paths

pin_cpu_paths()  # before numpy and torch are imported, as the CLI does

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from reconstruct.perception import load_perception, perceive_camera
from tactbench.cli import main as tactbench
from tactbench.dataset import open_dataset


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--images", type=int, default=40)
    args = p.parse_args()
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "speed.h5"
        tactbench(["generate", "--shapes", "bottle,camera,mug", "--per-category", "1",
                   "--touches", str(max(args.images // 3, 1)), "--quiet", "--out", str(data)])
        with open_dataset(data) as ds:
            recs = [ds.read(oid).touches for oid in ds.object_ids]
            sensor = ds.sensor
    print("| perception | network / MLP + Poisson (ms/image) | with the camera view (ms/image) |")
    print("|---|---|---|")
    for name in ("unet", "mlp-poisson"):
        perception = load_perception(name, sensor)
        perception(recs[0].rgb[:4], recs[0].no_contact)  # warm-up
        n, gel_s, all_s = 0, 0.0, 0.0
        for t in recs:
            start = time.perf_counter()
            perception(t.rgb, t.no_contact)
            gel_s += time.perf_counter() - start
            start = time.perf_counter()
            perceive_camera(name, t.rgb, t.no_contact, sensor)
            all_s += time.perf_counter() - start
            n += len(t)
        print(f"| {name} | {gel_s / n * 1e3:.1f} | {all_s / n * 1e3:.1f} |")
    print(f"\n{n} images, torch {torch.__version__}, 1 thread, "
          f"numpy {np.__version__}")


if __name__ == "__main__":
    main()
