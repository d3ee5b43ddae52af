"""Cross-machine determinism: stage-by-stage digests of the ``ci`` set under CPU emulations.

    python benchmarks/determinism.py [--touches 40] [--objects bottle-0000,mug-0000]

Two x86-64 machines run different SIMD code paths of the same wheels: numpy's runtime dispatch
(AVX-512 vs AVX2 transcendental and reduction loops), OpenBLAS's per-core kernels, OpenCV's
dispatched filters and IPP. This script runs the simulation of each object in a fresh process
under several such settings on this one machine (environment variables that make the
libraries take another CPU's path) and prints, per stage, whether the arrays are bit-identical
to the default run and the largest difference where they are not:

    mesh      vertices and faces of the normalised mesh
    cand      Poisson-disk candidate points
    pose      world_T_sensor of the kept touches (metres)
    height    orthographic indentation maps
    depth     virtual-camera depth maps
    normal    virtual-camera normal maps
    gel       deformed gel height maps
    rgb       tactile images (uint8)
    unet      depth, normals and mask the shipped U-Net perceives from rgb and the no-contact
              frame (``--perception unet``)
    mlp       the same from the shipped ``mlp-poisson`` perception

A stage that differs only where an earlier one does is inherited; the first differing stage is
where the machines diverge. The perception stages (unet, mlp) perceive the default run's images
in every variant, so that they compare the perception alone.
"""

from __future__ import annotations

from tactbench.executor import pin_cpu_paths

pin_cpu_paths()  # before numpy and torch are imported, as the CLI does

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

VARIANTS: dict[str, dict[str, str]] = {
    "default": {},
    "threads-1": {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"},
    "avx2-cpu": {  # an AVX2 machine without AVX-512 (e.g. AMD Zen 2/3, Intel Haswell)
        "NPY_DISABLE_CPU_FEATURES": "X86_V4",
        "OPENBLAS_CORETYPE": "Haswell",
        "OPENCV_CPU_DISABLE": "AVX512_SKX,AVX512_COMMON,AVX512_KNL,AVX512_KNM,AVX512_CNL,"
                              "AVX512_CLX,AVX512_ICL",
        "OPENCV_IPP": "avx2",
    },
    "sse-cpu": {  # an old machine: SSE4.2 paths only
        "NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4",
        "OPENBLAS_CORETYPE": "Nehalem",
        "OPENCV_CPU_DISABLE": "AVX512_SKX,AVX512_COMMON,AVX2,FMA3,AVX,FP16,POPCNT",
        "OPENCV_IPP": "sse42",
    },
    "zen": {"OPENBLAS_CORETYPE": "Zen", "NPY_DISABLE_CPU_FEATURES": "X86_V4",
            "OPENCV_IPP": "disabled"},
    # torch's, oneDNN's and MKL's generic kernels instead of the AVX2 ones tactbench pins
    "torch-generic": {"ATEN_CPU_CAPABILITY": "default", "ONEDNN_MAX_CPU_ISA": "SSE41",
                      "MKL_CBWR": "COMPATIBLE"},
}
STAGES = ("mesh", "cand", "pose", "height", "depth", "normal", "gel", "rgb", "unet", "mlp")


def _stage_arrays(object_id: str, touches: int, images: dict | None = None
                  ) -> dict[str, np.ndarray]:
    """Every stage's arrays of one object, computed in this process; the perception stages
    perceive ``images`` ({"<id>/rgb", "<id>/frame"}) where given."""
    from dataclasses import replace

    from reconstruct.perception import perceive_camera
    from tactbench.contact import simulate_contacts
    from tactbench.contact.sampling import poisson_disk_candidates
    from tactbench.pipeline import GenerateConfig, render_touches
    from tactbench.seeding import object_seed
    from tactbench.sensor.calibration import load_calibration
    from tactbench.sensor.optics import no_contact_frame
    from tactbench.sensor.presets import get_sensor
    from tactbench.shapes import load_object_mesh, resolve_shapes

    config = GenerateConfig()
    config = replace(config, contact=replace(config.contact, touches=touches))
    sensor = get_sensor(config.sensor)
    calibration = load_calibration(config.calibration, sensor)
    spec = next(s for s in resolve_shapes("ci") if s.object_id == object_id)
    mesh, _ = load_object_mesh(spec)
    world = mesh.copy()
    world.apply_scale(config.scale)
    seed = object_seed(config.seed, spec.object_id)
    cand, _ = poisson_disk_candidates(world, config.contact.candidates, seed)
    contacts = simulate_contacts(world, np.zeros(3), sensor, config.contact, seed=seed)
    gel, rgb = render_touches(contacts.height, contacts.press_depth, sensor, config,
                              calibration, seed)
    frame = no_contact_frame(calibration, sensor, config.optics, np.random.default_rng([seed, 1]))
    seen = {}
    shown = (images[f"{object_id}/rgb"], images[f"{object_id}/frame"]) if images else (rgb, frame)
    for stage, name in (("unet", "unet"), ("mlp", "mlp-poisson")):
        depth, normal, mask, _ = perceive_camera(name, *shown, sensor.to_dict())
        seen[stage] = np.concatenate([depth.ravel(), normal.ravel(), mask.ravel()])
    return {"mesh": np.concatenate([mesh.vertices.ravel(), mesh.faces.ravel()]),
            "cand": cand, "pose": contacts.pose, "height": contacts.height,
            "depth": contacts.depth, "normal": contacts.normal, "gel": gel, "rgb": rgb,
            "frame": frame,
            **seen}


def _run_variant(name: str, objects: list[str], touches: int, out: Path,
                 images: Path | None) -> None:
    """This script with ``--save`` in a fresh process under variant ``name``'s environment."""
    cmd = [sys.executable, __file__, "--save", str(out), "--touches", str(touches),
           "--objects", ",".join(objects), *(["--images", str(images)] if images else [])]
    subprocess.run(cmd, env={**os.environ, **VARIANTS[name]}, check=True)


def _compare(a: np.ndarray, b: np.ndarray) -> str:
    if a.shape != b.shape:
        return f"shape {a.shape}->{b.shape}"
    if np.array_equal(a, b):
        return "same"
    diff = np.abs(a.astype(np.float64) - b.astype(np.float64))
    return f"{diff.max():.1e} ({np.count_nonzero(diff)})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--touches", type=int, default=40)
    parser.add_argument("--objects", default="bottle-0000,bowl-0000,camera-0000,guitar-0000,"
                                              "jar-0000,mug-0000")
    parser.add_argument("--variants", default=",".join(VARIANTS))
    parser.add_argument("--save", help="compute in this process and write the arrays here")
    parser.add_argument("--images", help="with --save: perceive these runs' images")
    args = parser.parse_args()
    objects = args.objects.split(",")
    if args.save:
        images = dict(np.load(args.images)) if args.images else None
        np.savez(args.save, **{f"{o}/{k}": v for o in objects
                               for k, v in _stage_arrays(o, args.touches, images).items()})
        return
    names = args.variants.split(",")
    with tempfile.TemporaryDirectory() as tmp:
        files = {}
        for name in names:
            files[name] = Path(tmp) / f"{name}.npz"
            _run_variant(name, objects, args.touches, files[name],
                         files[names[0]] if name != names[0] else None)
        base = np.load(files[names[0]])
        report = {}
        for name in names[1:]:
            other = np.load(files[name])
            for o in objects:
                report[f"{name} {o}"] = {s: _compare(base[f"{o}/{s}"], other[f"{o}/{s}"])
                                         for s in STAGES}
    width = max(len(k) for k in report) + 2
    print(f"{'variant object':<{width}}" + "".join(f"{s:>18}" for s in STAGES))
    for key, row in report.items():
        print(f"{key:<{width}}" + "".join(f"{row[s]:>18}" for s in STAGES))
    print(json.dumps({"identical": all(v == "same" for r in report.values()
                                       for v in r.values()),
                      "stages": {s: "identical" if all(r[s] == "same" for r in report.values())
                                 else "differs" for s in STAGES}}))


if __name__ == "__main__":
    main()
