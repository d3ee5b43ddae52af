"""Gel grid <-> virtual camera: the camera view of a ball cap matches exact ray casting."""

import numpy as np

from reconstruct.perception.camera import camera_view, gel_view
from reconstruct.virtual_camera import VirtualCamera
from tactbench.sensor.physical import ball_press_height
from tactbench.sensor.presets import get_sensor

SENSOR = get_sensor("gelsight-mini")
CAM = VirtualCamera.from_sensor(SENSOR.to_dict())
R, DEPTH, CENTRE = 4e-3, 1.5e-3, (120.0, 100.0)  # metres, metres, (col, row) pixels


def _ball_centre() -> np.ndarray:
    """Ball centre in the camera frame (the cap's apex is DEPTH into the gel)."""
    x = (CENTRE[0] + 0.5 - SENSOR.cols / 2) * SENSOR.pixel_size
    y = (CENTRE[1] + 0.5 - SENSOR.rows / 2) * SENSOR.pixel_size
    return np.array([x, y, CAM.offset + R - DEPTH])


def _ray_cast() -> tuple[np.ndarray, np.ndarray]:
    """Exact z-depth and outward normals (camera = sensor axes) of every camera pixel."""
    d = CAM.pixel_rays().reshape(-1, 3)
    c = _ball_centre()
    b = d @ c
    a = (d * d).sum(1)
    disc = b * b - a * (c @ c - R * R)
    t = np.where(disc > 0, (b - np.sqrt(np.maximum(disc, 0))) / a, 0)
    p = d * t[:, None]
    hit = (disc > 0) & (p[:, 2] < CAM.offset)
    normal = (p - c) / R
    return (np.where(hit, p[:, 2], 0).reshape(CAM.rows, CAM.cols),
            np.where(hit[:, None], normal, 0).reshape(CAM.rows, CAM.cols, 3))


def _gel_normals(height: np.ndarray) -> np.ndarray:
    dx = (np.arange(SENSOR.cols) - CENTRE[0]) * SENSOR.pixel_size
    dy = (np.arange(SENSOR.rows) - CENTRE[1]) * SENSOR.pixel_size
    xx, yy = np.meshgrid(dx, dy)
    n = np.stack([xx, yy, -np.sqrt(np.maximum(R * R - xx * xx - yy * yy, 0))], -1) / R
    return np.where(height[..., None] > 0, n, 0).astype(np.float32)


def test_camera_view_of_a_ball_matches_ray_casting():
    height = ball_press_height(SENSOR, CENTRE, R, DEPTH)
    depth, normal, mask = camera_view(height, height > 0, _gel_normals(height), CAM)
    true_depth, true_normal = _ray_cast()
    true_mask = true_depth > 0
    iou = (mask & true_mask).sum() / (mask | true_mask).sum()
    inner = mask & true_mask
    # measured: IoU 1.0; depth error median 0.3 um, 99th percentile 2.5 um (steep rim pixels);
    # normals 0.4 deg median (nearest samples of the gel grid)
    assert iou > 0.99
    err = np.abs(depth[inner] - true_depth[inner])
    assert np.median(err) < 1e-6 and np.percentile(err, 99) < 1e-5
    cos = (normal[inner] * true_normal[inner]).sum(-1)
    assert np.median(cos) > np.cos(np.radians(1.0))


def test_gel_view_brings_camera_maps_back_to_the_gel_grid():
    height = ball_press_height(SENSOR, CENTRE, R, DEPTH)
    normal = _gel_normals(height)
    _, cam_normal, _ = camera_view(height, height > 0, normal, CAM)
    back = gel_view(cam_normal, height, CAM)
    inner = height > 2e-4  # away from the rim, where the two grids' sampling differs
    cos = (back[inner] * normal[inner]).sum(-1)
    assert np.median(cos) > np.cos(np.radians(1.0))
