"""Pressing: orthographic indentation map, contact mask, and the virtual-camera depth map."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tactbench.contact.config import ContactConfig
from tactbench.contact.poses import grid_offsets
from tactbench.contact.ray_grids import camera_grid, ortho_grid
from tactbench.contact.raycast import Hits, Scene
from tactbench.sensor.deformation import nonzero_box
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
        xs: (W,) float64 pixel-centre x of each column; ys: (H,) pixel-centre y of each row
            (the pixel convention of the brief: x along columns, y along rows, centred on 0).
        gel: (H*W,) undeformed gel surface z at the pixel centres (zeros for a flat gel).
        dome_radius: cap radius, or None for a flat gel.
        standoff: distance of the pressing plane behind the first contact, metres.
        x, y: (H*W,) float64 pixel-centre coordinates, row-major.
        buffer: (H*W, 6) float32 scratch space for one grid of rays.

    The virtual camera's ray of pixel (r, c) has direction (x_c / f, y_r / f, 1): it crosses
    the gel plane exactly at that pixel's orthographic centre.
    """

    xs: np.ndarray
    ys: np.ndarray
    gel: np.ndarray
    dome_radius: float | None
    standoff: float
    x: np.ndarray
    y: np.ndarray
    buffer: np.ndarray


def sensor_rays(sensor: SensorSpec, config: ContactConfig) -> SensorRays:
    """Ray layouts of ``sensor`` (see :class:`SensorRays`)."""
    xy = grid_offsets(sensor.rows, sensor.cols, sensor.width, sensor.height)
    radius = dome_radius(sensor, config.dome_height) if config.dome else None
    gel = dome_profile(xy[:, 0], xy[:, 1], radius)
    return SensorRays(xs=xy[:sensor.cols, 0].copy(), ys=xy[::sensor.cols, 1].copy(), gel=gel,
                      dome_radius=radius, standoff=float(config.standoff), x=xy[:, 0].copy(),
                      y=xy[:, 1].copy(), buffer=np.empty((len(xy), 6), dtype=np.float32))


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


COARSE = 4  # pixel stride of the first pressing cast, which finds where the contact can be


def _cast_ortho(scene: Scene, rays: SensorRays, hit: np.ndarray, rotation: np.ndarray,
                box: tuple[int, int, int, int], step: int = 1) -> Hits:
    r0, r1, c0, c1 = box
    n = len(range(r0, r1, step)) * len(range(c0, c1, step))
    ortho_grid(rays.xs, rays.ys, -rays.standoff, rotation, hit,
               np.array([r0, r1, c0, c1, step]), rays.buffer[:n])
    return scene.cast_rays(rays.buffer[:n])


def _window_index(box: tuple[int, int, int, int], cols: int) -> np.ndarray:
    """Row-major flat pixel indices of ``box`` = (r0, r1, c0, c1) in an image ``cols`` wide."""
    r0, r1, c0, c1 = box
    return (np.arange(r0, r1)[:, None] * cols + np.arange(c0, c1)[None, :]).ravel()


def contact_window(coarse: Hits, rays: SensorRays, depth: float, sensor: SensorSpec
                   ) -> tuple[int, int, int, int]:
    """Pixel box that holds every pixel that can touch the gel, from the coarse cast.

    A pixel is in contact when its surface lies within ``depth`` of the deepest surface point
    (relative to the gel). Every coarse sample within that plus a slope allowance (3 coarse
    steps of 70-degree surface) of the deepest coarse sample, grown by one coarse step, is kept.
    """
    rows, cols = sensor.rows, sensor.cols
    gel = rays.gel.reshape(rows, cols)[COARSE // 2::COARSE, COARSE // 2::COARSE].ravel()
    v = np.where(coarse.surface, coarse.t - rays.standoff - gel, np.inf)
    allowance = 3.0 * COARSE * sensor.pixel_size
    shape = len(range(COARSE // 2, rows, COARSE)), len(range(COARSE // 2, cols, COARSE))
    near = (v <= v.min() + depth + allowance).reshape(shape)
    r = np.flatnonzero(near.any(axis=1)) * COARSE + COARSE // 2
    c = np.flatnonzero(near.any(axis=0)) * COARSE + COARSE // 2
    return (max(0, r[0] - COARSE), min(rows, r[-1] + COARSE + 1),
            max(0, c[0] - COARSE), min(cols, c[-1] + COARSE + 1))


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

    The orthographic pixel grid is cast along +z from a plane ``standoff`` behind the
    first-contact point ``hit`` (3,): every ``COARSE``-th pixel first, then every pixel of the
    :func:`contact_window` (the whole image again if the contact reaches the window's edge);
    the gel (flat or dome) is then placed so that the object's deepest point indents it by
    exactly ``depth``. Returns a :class:`Press`, or the rejection reason: "collision" (more
    than ``max_inside_fraction`` of the coarse rays start inside a closed object, i.e. the
    sensor body would overlap it) or "small_contact" (no hit, or fewer than
    ``min_contact_fraction`` of the pixels in contact).
    """
    rows, cols = sensor.rows, sensor.cols
    coarse = _cast_ortho(scene, rays, hit, rotation, (COARSE // 2, rows, COARSE // 2, cols),
                         COARSE)
    if coarse.inside.mean() > config.max_inside_fraction:
        return "collision"
    if not coarse.surface.any():
        return "small_contact"
    box = contact_window(coarse, rays, depth, sensor)
    pressed = _press_window(scene, rays, hit, rotation, depth, box, sensor, config)
    if pressed is None:  # the contact reaches the window's edge: press the whole image
        pressed = _press_window(scene, rays, hit, rotation, depth, (0, rows, 0, cols), sensor,
                                config)
    return pressed


def _press_window(scene: Scene, rays: SensorRays, hit: np.ndarray, rotation: np.ndarray,
                  depth: float, box: tuple[int, int, int, int], sensor: SensorSpec,
                  config: ContactConfig) -> Press | str | None:
    """The press computed from the pixels of ``box``; None when contact reaches its edge."""
    r0, r1, c0, c1 = box
    rows, cols = sensor.rows, sensor.cols
    hits = _cast_ortho(scene, rays, hit, rotation, box)
    index = _window_index(box, cols)
    gel, x, y = rays.gel[index], rays.x[index], rays.y[index]
    surface = hits.surface
    if not surface.any():
        return "small_contact"
    s = np.where(surface, hits.t - rays.standoff, np.inf)  # object surface z relative to hit
    offset = depth + np.min(s[surface] - gel[surface])  # gel plane position along z
    h = np.where(surface, np.maximum(gel + offset - s, 0.0), 0.0)
    window = h.reshape(r1 - r0, c1 - c0)
    edges = [(r0 > 0, window[0]), (r1 < rows, window[-1]), (c0 > 0, window[:, 0]),
             (c1 < cols, window[:, -1])]
    if any(inner and (edge > 0).any() for inner, edge in edges):
        return None
    mask = h > config.mask_threshold
    n_contact = int(np.count_nonzero(mask))
    if n_contact == 0 or n_contact < config.min_contact_fraction * rows * cols:
        return "small_contact"
    w = np.where(mask, h, 0.0)
    total = float(np.sum(w))
    cx, cy = weighted_sum(x, w) / total, weighted_sum(y, w) / total
    j = int(np.argmin(np.where(mask, (x - cx) ** 2 + (y - cy) ** 2, np.inf)))
    contact_point = hit + rotate(np.array([x[j], y[j], hits.t[j] - rays.standoff]), rotation)
    pose = np.eye(4)
    pose[:3, :3] = rotation
    pose[:3, 3] = hit + offset * rotation[:, 2]
    height = np.zeros((rows, cols), dtype=np.float32)
    height[r0:r1, c0:c1] = window
    full_mask = np.zeros((rows, cols), dtype=bool)
    full_mask[r0:r1, c0:c1] = mask.reshape(window.shape)
    return Press(pose=pose, height=height, mask=full_mask, contact_point=contact_point,
                 press_depth=float(h.max()))


def camera_box(mask: np.ndarray, depth: float, sensor: SensorSpec, config: ContactConfig
               ) -> tuple[int, int, int, int] | None:
    """Pixel box (r0, r1, c0, c1) that holds every virtual-camera contact pixel, or None.

    A camera pixel in contact sees an object point X that penetrates the gel by at most
    ``reach`` = 2 x depth (plus the dome height), so X lies at most ``reach`` in front of the
    gel plane, where the orthographic ray at X's (x, y) is in contact too. The camera ray meets
    X at (x, y) = pixel position x (1 - |z| / f): the pixel lies at most 1 / (1 - reach / f)
    farther from the image centre than the orthographic contact. So the orthographic mask's box,
    scaled away from the centre by that factor, plus 2 pixels, bounds the camera's contact.
    """
    box = nonzero_box(mask, 0)
    if box is None:
        return None
    reach = 2.0 * depth + (config.dome_height if config.dome else 0.0)
    if reach >= 0.5 * sensor.camera_offset:
        return 0, sensor.rows, 0, sensor.cols
    factor = 1.0 / (1.0 - reach / sensor.camera_offset)
    out = []
    for lo, hi, size in ((box[0], box[1], sensor.rows), (box[2], box[3], sensor.cols)):
        a, b = lo - size / 2.0, hi - size / 2.0
        out += [max(0, int(np.floor(size / 2.0 + min(a, a * factor))) - 2),
                min(size, int(np.ceil(size / 2.0 + max(b, b * factor))) + 2)]
    return out[0], out[1], out[2], out[3]


def virtual_camera(
    scene: Scene,
    rays: SensorRays,
    press: Press,
    sensor: SensorSpec,
    config: ContactConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """Depth and normal maps of the pinhole camera ``camera_offset`` behind the gel.

    A pixel shows the first object hit along its perspective ray when that hit penetrates the
    undeformed gel surface by more than ``mask_threshold`` and at most 2 x the press depth
    (deeper hits would be inside the sensor body); other pixels are 0. Only the pixels of
    :func:`camera_box` are cast; the others cannot be in contact.

    Returns:
        depth (H, W) float32 camera z-depth in metres (0 = no contact) and normal (H, W, 3)
        float32 outward unit surface normals in the sensor frame (zeros where depth is 0).
    """
    depth_map = np.zeros((sensor.rows, sensor.cols), dtype=np.float32)
    normal_map = np.zeros((sensor.rows, sensor.cols, 3), dtype=np.float32)
    box = camera_box(press.mask, press.press_depth, sensor, config)
    if box is None:
        return depth_map, normal_map
    r0, r1, c0, c1 = box
    rotation = press.pose[:3, :3]
    camera = press.pose[:3, 3] - sensor.camera_offset * rotation[:, 2]
    n = (r1 - r0) * (c1 - c0)
    camera_grid(rays.xs, rays.ys, sensor.camera_offset, rotation, camera, np.array(box),
                rays.buffer[:n])
    hits = scene.cast_rays(rays.buffer[:n])
    t = np.where(hits.surface, hits.t, np.inf)
    finite = np.isfinite(t)
    tt = np.where(finite, t, 0.0)
    index = _window_index(box, sensor.cols)
    f = sensor.camera_offset
    z_gel = dome_profile(rays.x[index] / f * tt, rays.y[index] / f * tt, rays.dome_radius)
    penetration = z_gel - (tt - f)
    contact = (finite & (penetration > config.mask_threshold)
               & (penetration <= 2.0 * press.press_depth))
    depth_map[r0:r1, c0:c1] = np.where(contact, tt, 0.0).reshape(r1 - r0, c1 - c0)
    normal = np.zeros((n, 3), dtype=np.float32)
    normal[contact] = rotate_inverse(hits.normal[contact], rotation)
    normal_map[r0:r1, c0:c1] = normal.reshape(r1 - r0, c1 - c0, 3)
    return depth_map, normal_map
