"""Pressing: orthographic indentation map, contact mask, and the virtual-camera depth map."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tactbench.contact.config import ContactConfig
from tactbench.contact.poses import grid_offsets
from tactbench.contact.raycast import Scene
from tactbench.sensor.presets import SensorSpec
from tactbench.vec import rotate, rotate_inverse, weighted_sum


def dome_radius(sensor: SensorSpec, dome_height: float) -> float:
    """Radius (m) of the spherical cap that drops ``dome_height`` from centre to the corners."""
    rho2 = (sensor.width / 2.0) ** 2 + (sensor.height / 2.0) ** 2
    return (rho2 + dome_height**2) / (2.0 * dome_height)


def dome_profile(x: np.ndarray, y: np.ndarray, radius: float | None) -> np.ndarray:
    """Undeformed gel surface z(x, y) in the sensor frame (m): 0 at the centre, <= 0 elsewhere.

    ``radius`` None -> flat gel (zeros). Outside the cap's reach the surface is clamped to -radius.
    """
    x = np.asarray(x, dtype=np.float64)
    if radius is None:
        return np.zeros_like(x)
    r2 = np.minimum(x**2 + np.asarray(y, dtype=np.float64) ** 2, radius**2)
    return np.sqrt(radius**2 - r2) - radius


@dataclass(frozen=True)
class SensorRays:
    """Per-sensor ray layouts in the sensor frame, computed once per call.

    Attributes:
        xy: (H*W, 2) pixel-centre (x, y) on the gel, row-major (pixel convention of the brief).
        gel: (H*W,) undeformed gel surface z at the pixel centres (zeros for a flat gel).
        cam_dirs: (H*W, 3) virtual-camera ray directions with z = 1, through the pixel centres
            (u, v) = (c + 0.5, r + 0.5) with cx = cols / 2, cy = rows / 2, so the ray of pixel
            (r, c) crosses the gel plane exactly at that pixel's orthographic centre.
        dome_radius: cap radius, or None for a flat gel.
        local: (H*W, 3) float32 pressing-ray origins (x, y, -standoff) relative to the first
            contact, in the sensor frame.
        x, y: (H*W,) float64 pixel-centre coordinates (the columns of ``xy``).
    """

    xy: np.ndarray
    gel: np.ndarray
    cam_dirs: np.ndarray
    dome_radius: float | None
    local: np.ndarray
    x: np.ndarray
    y: np.ndarray


def sensor_rays(sensor: SensorSpec, config: ContactConfig) -> SensorRays:
    """Ray layouts of ``sensor`` (see :class:`SensorRays`)."""
    xy = grid_offsets(sensor.rows, sensor.cols, sensor.width, sensor.height)
    radius = dome_radius(sensor, config.dome_height) if config.dome else None
    gel = dome_profile(xy[:, 0], xy[:, 1], radius)
    cam_dirs = np.column_stack([xy / sensor.camera_offset, np.ones(len(xy))])
    local = np.column_stack([xy, np.full(len(xy), -config.standoff)]).astype(np.float32)
    return SensorRays(xy=xy, gel=gel, cam_dirs=cam_dirs.astype(np.float32), dome_radius=radius,
                      local=local, x=xy[:, 0].copy(), y=xy[:, 1].copy())


@dataclass(frozen=True)
class Press:
    """One pressed touch.

    Attributes:
        pose: (4, 4) float64 world_T_sensor; origin at the centre of the undeformed gel surface.
        height: (H, W) float32 orthographic object indentation into the gel, metres (>= 0).
        mask: (H, W) bool, height > mask_threshold.
        contact_point: (3,) world surface point under the contact pixel nearest to the
            indentation-weighted centroid of the mask.
        press_depth: max(height), metres.
    """

    pose: np.ndarray
    height: np.ndarray
    mask: np.ndarray
    contact_point: np.ndarray
    press_depth: float


def press_touch(
    scene: Scene,
    rays: SensorRays,
    hit: np.ndarray,
    rotation: np.ndarray,
    depth: float,
    sensor: SensorSpec,
    config: ContactConfig,
) -> Press | str:
    """Press the sensor with orientation ``rotation`` (3, 3) along its +z onto the object.

    The full orthographic pixel grid is cast along +z from a plane ``standoff`` behind the
    first-contact point ``hit`` (3,); the gel (flat or dome) is then placed so that the object's
    deepest point indents it by exactly ``depth``. Returns a :class:`Press`, or the rejection
    reason: "collision" (more than ``max_inside_fraction`` of the rays start inside a closed
    object, i.e. the sensor body would overlap it) or "small_contact" (no hit, or fewer than
    ``min_contact_fraction`` of the pixels in contact).
    """
    z = rotation[:, 2]
    standoff = config.standoff
    origins = rotate(rays.local, rotation)
    origins += hit.astype(np.float32)
    hits = scene.cast(origins, z)
    if hits.inside.mean() > config.max_inside_fraction:
        return "collision"
    surface = hits.surface
    if not surface.any():
        return "small_contact"
    s = np.where(surface, hits.t - standoff, np.inf)  # object surface z relative to ``hit``
    offset = depth + np.min(s[surface] - rays.gel[surface])  # gel plane position along z
    h = np.where(surface, np.maximum(rays.gel + offset - s, 0.0), 0.0)
    mask = h > config.mask_threshold
    n_contact = int(np.count_nonzero(mask))
    if n_contact == 0 or n_contact < config.min_contact_fraction * mask.size:
        return "small_contact"
    w = np.where(mask, h, 0.0)
    total = float(np.sum(w))
    cx, cy = weighted_sum(rays.x, w) / total, weighted_sum(rays.y, w) / total
    d2 = np.where(mask, (rays.x - cx) ** 2 + (rays.y - cy) ** 2, np.inf)
    j = int(np.argmin(d2))
    contact_point = hit + rotate(rays.local[j].astype(np.float64) + [0.0, 0.0, hits.t[j]], rotation)
    pose = np.eye(4)
    pose[:3, :3] = rotation
    pose[:3, 3] = hit + offset * z
    return Press(
        pose=pose,
        height=h.reshape(sensor.rows, sensor.cols).astype(np.float32),
        mask=mask.reshape(sensor.rows, sensor.cols),
        contact_point=contact_point,
        press_depth=float(h.max()),
    )


def virtual_camera(
    scene: Scene,
    rays: SensorRays,
    pose: np.ndarray,
    depth: float,
    sensor: SensorSpec,
    config: ContactConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """Depth and normal maps of the pinhole camera ``camera_offset`` behind the gel.

    A pixel shows the first object hit along its perspective ray when that hit penetrates the
    undeformed gel surface by more than ``mask_threshold`` and at most 2 x ``depth`` (deeper hits
    would be inside the sensor body); other pixels are 0.

    Returns:
        depth (H, W) float32 camera z-depth in metres (0 = no contact) and normal (H, W, 3)
        float32 outward unit surface normals in the sensor frame (zeros where depth is 0).
    """
    rotation = pose[:3, :3]
    camera = pose[:3, 3] - sensor.camera_offset * rotation[:, 2]
    hits = scene.cast(camera, rotate(rays.cam_dirs, rotation))
    t = np.where(hits.surface, hits.t, np.inf)
    finite = np.isfinite(t)
    tt = np.where(finite, t, 0.0)
    z_gel = dome_profile(rays.cam_dirs[:, 0] * tt, rays.cam_dirs[:, 1] * tt, rays.dome_radius)
    penetration = z_gel - (tt - sensor.camera_offset)
    contact = finite & (penetration > config.mask_threshold) & (penetration <= 2.0 * depth)
    depth_map = np.where(contact, tt, 0.0).astype(np.float32)
    normal = np.where(contact[:, None], rotate_inverse(hits.normal, rotation), 0.0)
    return (depth_map.reshape(sensor.rows, sensor.cols),
            normal.reshape(sensor.rows, sensor.cols, 3))
