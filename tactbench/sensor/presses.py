"""Ball presses as a dataset record: the data a sensor's ``mlp-poisson`` perception fits from.

A press of a ball of radius R, ``depth`` deep at pixel centre (cx, cy), indents the gel by the
spherical cap ``sqrt(R^2 - r^2) - (R - depth)``. Its ``depth`` and ``normal`` maps are exact:
each virtual-camera pixel ray is intersected with the ball (contact where the hit lies in front
of the undeformed gel plane). Real presses take the circle found in each image
(``find_contact_circle``; depth from the circle radius a: ``R - sqrt(R^2 - a^2)``); synthetic
ones are rendered with the simulator's own deformation and optics from a calibration table.
Poses are the identity (sensor frame = world frame).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import trimesh

from tactbench.dataset import ObjectRecord, TouchSet
from tactbench.errors import TactbenchError
from tactbench.sensor.calibrate import find_contact_circle, random_presses
from tactbench.sensor.calibration import CalibrationTable
from tactbench.sensor.deformation import DeformationConfig, deform_gel
from tactbench.sensor.optics import OpticsConfig, no_contact_frame, render_tactile
from tactbench.sensor.physical import ball_press_height
from tactbench.sensor.presets import SensorSpec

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


def presses_from_images(images: Sequence[np.ndarray], background: np.ndarray, radius: float,
                        sensor: SensorSpec) -> ObjectRecord:
    """The record of real ball-press images (circles found as ``tactbench calibrate`` does)."""
    presses = []
    for i, img in enumerate(images):
        cx, cy, a = find_contact_circle(img, background)
        if not 0 < a < 1.1 * radius / sensor.pixel_size:  # 10 %: the circle fit's own error
            raise TactbenchError(f"press image {i}: contact circle of {a:.1f} px does not fit a "
                                 f"ball of radius {radius * 1e3:g} mm; check --ball-radius")
        a_m = min(a * sensor.pixel_size, radius)
        presses.append((cx, cy, radius - float(np.sqrt(radius**2 - a_m**2))))
    return press_record(images, background, presses, radius, sensor)


def synthetic_presses(sensor: SensorSpec, calibration: CalibrationTable, n: int, seed: int,
                      radius: float = 2e-3, optics: OpticsConfig | None = None) -> ObjectRecord:
    """``n`` presses rendered with the simulator's deformation and lookup optics."""
    optics = optics or OpticsConfig()
    rng = np.random.default_rng(seed)
    presses = random_presses(sensor, n, rng, radius)
    gels, images = [], []
    for cx, cy, depth in presses:
        gel = deform_gel(ball_press_height(sensor, (cx, cy), radius, depth), depth,
                         DeformationConfig())
        gels.append(gel)
        images.append(render_tactile(gel, calibration, sensor, optics, rng))
    background = no_contact_frame(calibration, sensor, optics, rng)
    return press_record(images, background, presses, radius, sensor, gels)
