"""Between the gel's orthographic pixel grid and the virtual camera's perspective view.

Perception works on the gel grid: pixel (r, c) of a tactile image sees the gel point
``x = (c + 0.5 - W/2) p``, ``y = (r + 0.5 - H/2) p`` (p = pixel size) at sensor
``z = -height``. The dataset's depth and normal maps are the virtual camera's view (a pinhole
``offset`` behind the gel), where the same point lands at column
``(c + 0.5 - W/2) offset / (offset - height) + W/2 - 0.5`` (and likewise for rows): up to 5 %
farther from the centre at 1 mm indentation. These two functions map one grid onto the other.

The resampling is a compiled pass (``kernels.camera_rays``: separate float32 multiplies and
adds in a fixed order) rather than ``cv2.remap``, whose SIMD paths differ per CPU in the last
bits: the perceived depth must be the same on every machine (docs/reproducibility.md).
"""

from __future__ import annotations

import numpy as np

from reconstruct.perception.kernels import camera_rays
from reconstruct.virtual_camera import VirtualCamera

CAMERA_ITERATIONS = 4  # fixed-point steps of the ray / gel-surface intersection


def _scaled_grid(camera: VirtualCamera, factor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates (cols, rows) of the image grid scaled by ``factor`` about the centre."""
    cols = np.arange(camera.cols, dtype=np.float32) + 0.5 - camera.cols / 2
    rows = np.arange(camera.rows, dtype=np.float32) + 0.5 - camera.rows / 2
    u = cols[None, :] * factor + (camera.cols / 2 - 0.5)
    v = rows[:, None] * factor + (camera.rows / 2 - 0.5)
    return u.astype(np.float32), v.astype(np.float32)


def _nearest(image: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Sample (H, W[, C]) ``image`` at float32 pixel coordinates (u = column, v = row; pixel
    centres at integers), nearest (ties round up), the nearest edge pixel outside."""
    h, w = image.shape[:2]
    rows = np.clip(np.floor(v + 0.5).astype(np.int64), 0, h - 1)
    cols = np.clip(np.floor(u + 0.5).astype(np.int64), 0, w - 1)
    return image[rows, cols]


def camera_view(height: np.ndarray, mask: np.ndarray, normal: np.ndarray,
                camera: VirtualCamera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The virtual camera's depth, normal and mask of one touch perceived on the gel grid.

    Args:
        height: (H, W) float32 indentation of the object, metres (>= 0), gel grid.
        mask: (H, W) bool contact on the gel grid.
        normal: (H, W, 3) float32 unit outward normals (sensor frame) on the gel grid.

    Returns:
        depth (H, W) float32 z-depth in metres (0 off contact), normal (H, W, 3) float32
        (0 off contact) and mask (H, W) bool = depth > 0, all per camera pixel. Each camera ray
        meets the surface where ``z = offset - height(x, y)``, solved by fixed-point iteration
        with bilinear height samples; mask and normal are sampled nearest at that point.
    """
    return camera_rays(np.ascontiguousarray(height, dtype=np.float32),
                       np.ascontiguousarray(mask, dtype=bool),
                       np.ascontiguousarray(normal, dtype=np.float32), camera.offset,
                       CAMERA_ITERATIONS)


def gel_view(camera_map: np.ndarray, height: np.ndarray, camera: VirtualCamera) -> np.ndarray:
    """Sample a per-camera-pixel map (H, W[, C]) at each gel pixel's surface point (nearest).

    The inverse of :func:`camera_view`'s resampling: used to bring the dataset's normals onto
    the gel grid as training targets.
    """
    factor = np.float32(camera.offset) / (np.float32(camera.offset) - height.astype(np.float32))
    u, v = _scaled_grid(camera, factor)
    return _nearest(np.asarray(camera_map, dtype=np.float32), u, v)
