"""Ball presses as a dataset: the data a sensor's ``mlp-poisson`` perception fits from.

A press of a ball of radius R, ``depth`` deep at pixel centre (cx, cy), indents the gel by the
spherical cap ``sqrt(R^2 - r^2) - (R - depth)``. Its ``depth`` and ``normal`` maps are exact:
each virtual-camera pixel ray is intersected with the ball (contact where the hit lies in front
of the undeformed gel plane). Real presses take each press's contact circle (depth from its
radius a: ``R - sqrt(R^2 - a^2)``) and, as ``gel``, the cap through the deformation fitted with
their calibration (what mlp-poisson learns gradients from); synthetic ones are rendered with the
simulator's own deformation and optics from a calibration table. Poses are the identity
(sensor frame = world frame).

A press dataset holds one object per split, ``presses-train`` and ``presses-heldout`` (the
seeded split of ``tactbench calibrate --holdout``), and the root attribute ``presses``:
ball radius, source, and per object the press names, circles and ``split``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import trimesh

from tactbench.dataset.records import ObjectRecord, TouchSet
from tactbench.dataset.splits import SPLITS, press_object_id
from tactbench.dataset.writer import DatasetWriter
from tactbench.sensor.calibrate import random_presses
from tactbench.sensor.calibration import CalibrationTable
from tactbench.sensor.deformation import DeformationConfig, calibrated_deformation, deform_gel
from tactbench.sensor.fit_report import Ball
from tactbench.sensor.optics import OpticsConfig, no_contact_frame, render_tactile
from tactbench.sensor.physical import ball_press_height
from tactbench.sensor.presets import SensorSpec
from tactbench.sensor.press_sets import PressSet, split_presses

MASK_THRESHOLD = 1e-5  # metres, as the contact stage's default


def _camera_maps(sensor: SensorSpec, centre: tuple[float, float], radius: float,
                 depth: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact virtual-camera z-depth (H, W) and outward normals (H, W, 3) of one press."""
    p = sensor.pixel_size
    c = np.array([(centre[0] + 0.5 - sensor.cols / 2) * p, (centre[1] + 0.5 - sensor.rows / 2) * p,
                  sensor.camera_offset + radius - depth])
    f = sensor.focal
    u = (np.arange(sensor.cols) + 0.5 - sensor.cols / 2) / f
    v = (np.arange(sensor.rows) + 0.5 - sensor.rows / 2) / f
    uu, vv = np.meshgrid(u, v)
    d = np.stack([uu, vv, np.ones_like(uu)], -1)
    b = d @ c
    a = (d * d).sum(-1)
    disc = b * b - a * (c @ c - radius * radius)
    t = (b - np.sqrt(np.maximum(disc, 0.0))) / a
    hit = (disc > 0) & (t < sensor.camera_offset)
    z = np.where(hit, t, 0.0)
    normal = np.where(hit[..., None], (d * t[..., None] - c) / radius, 0.0)
    return z.astype(np.float32), normal.astype(np.float32)


def press_record(images: Sequence[np.ndarray], background: np.ndarray,
                 presses: Sequence[tuple[float, float, float]], radius: float,
                 sensor: SensorSpec, gels: Sequence[np.ndarray] | None = None,
                 object_id: str = "ball-presses") -> ObjectRecord:
    """One record of K presses (cx, cy, depth) with their (H, W, 3) uint8 images.

    ``gels`` are the rendered gel surfaces (synthetic presses); None: the caps themselves.
    """
    height = np.stack([ball_press_height(sensor, (cx, cy), radius, d) for cx, cy, d in presses])
    mask = height > MASK_THRESHOLD
    depth, normal = zip(*(_camera_maps(sensor, (cx, cy), radius, d) for cx, cy, d in presses),
                        strict=True)
    k = len(presses)
    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.5 / np.sqrt(3.0))
    touches = TouchSet(
        rgb=np.stack(images), height=height,
        gel=height if gels is None else np.stack(gels).astype(np.float32),
        depth=np.stack(depth), normal=np.stack(normal), mask=mask,
        pose=np.tile(np.eye(4), (k, 1, 1)),
        press_depth=np.array([d for *_, d in presses], np.float32),
        contact_area=(mask.sum((1, 2)) * sensor.pixel_size**2).astype(np.float32),
        contact_point=np.zeros((k, 3)), no_contact=background,
    )
    return ObjectRecord(object_id=object_id, category="ball", prompt="a ball",
                        source="ball presses", seed=None, scale=radius * 2 * np.sqrt(3.0),
                        vertices=ball.vertices, faces=ball.faces.astype(np.int32),
                        touches=touches)


def press_set_record(presses: PressSet, ball: Ball, gels: np.ndarray | None = None,
                     object_id: str = "ball-presses") -> ObjectRecord:
    """The record of a press set: each press ``ball.depth(a)`` deep at its circle's centre."""
    caps = [(cx, cy, ball.depth(a)) for cx, cy, a in presses.circles]
    return press_record(list(presses.images), presses.background, caps, ball.radius,
                        ball.sensor, gels, object_id)


def write_press_dataset(out: Path, presses: PressSet, ball: Ball, holdout: float, seed: int,
                        gels: np.ndarray | None = None) -> dict[str, list[str]]:
    """Write ``presses`` as a press dataset (one object per non-empty split); returns the
    press names per split. The split is ``split_presses(len, holdout, seed)``, the same one
    ``tactbench calibrate`` fits and scores with."""
    index = dict(zip(SPLITS, split_presses(len(presses), holdout, seed), strict=True))
    objects = {}
    for split, idx in index.items():
        if len(idx):
            objects[press_object_id(split)] = {
                "split": split, "names": [presses.names[i] for i in idx],
                "circles": np.round(presses.circles[idx], 3).tolist()}
    settings = {"sensor": ball.sensor.to_dict(),
                "presses": {"ball_radius": ball.radius, "source": presses.source,
                            "holdout": holdout, "seed": seed, "objects": objects}}
    with DatasetWriter(out, settings) as writer:
        for split, idx in index.items():
            if not len(idx):
                continue
            writer.write(press_set_record(presses.subset(idx), ball,
                                          None if gels is None else gels[idx],
                                          press_object_id(split)))
    return {split: [presses.names[i] for i in idx] for split, idx in index.items()}


def synthetic_press_set(sensor: SensorSpec, calibration: CalibrationTable, n: int, seed: int,
                        radius: float = 2e-3, optics: OpticsConfig | None = None
                        ) -> tuple[PressSet, np.ndarray]:
    """``n`` presses rendered with the simulator's deformation and lookup optics, and their
    rendered gels (K, H, W) float32 m."""
    optics = optics or OpticsConfig()
    deformation = calibrated_deformation(DeformationConfig(), calibration.meta)
    rng = np.random.default_rng(seed)
    circles, gels, images = [], [], []
    for cx, cy, depth in random_presses(sensor, n, rng, radius):
        gel = deform_gel(ball_press_height(sensor, (cx, cy), radius, depth), depth, deformation)
        gels.append(gel)
        images.append(render_tactile(gel, calibration, sensor, optics, rng))
        circles.append((cx, cy, np.sqrt(2 * radius * depth - depth * depth) / sensor.pixel_size))
    background = no_contact_frame(calibration, sensor, optics, rng)
    names = tuple(f"press-{k:03d}" for k in range(n))
    return (PressSet(np.stack(images), background, np.asarray(circles), names,
                     f"{n} synthetic presses"), np.stack(gels))
