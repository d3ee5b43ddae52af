"""Between the gel's orthographic pixel grid and the virtual camera's perspective view.

Perception works on the gel grid: pixel (r, c) of a tactile image sees the gel point
``x = (c + 0.5 - W/2) p``, ``y = (r + 0.5 - H/2) p`` (p = pixel size) at sensor
``z = -height``. The dataset's depth and normal maps are the virtual camera's view (a pinhole
``offset`` behind the gel), where the same point lands at column
``(c + 0.5 - W/2) offset / (offset - height) + W/2 - 0.5`` (and likewise for rows): up to 5 %
farther from the centre at 1 mm indentation. These two functions map one grid onto the other.

The resampling is plain numpy (``_sample``: separate multiplies and adds in a fixed order)
rather than ``cv2.remap``, whose SIMD paths differ per CPU in the last bits: the perceived
depth must be the same on every machine (docs/reproducibility.md).
"""

from __future__ import annotations

import numpy as np

from reconstruct.virtual_camera import VirtualCamera

CAMERA_ITERATIONS = 4  # fixed-point steps of the ray / gel-surface intersection


def _scaled_grid(camera: VirtualCamera, factor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates (cols, rows) of the image grid scaled by ``factor`` about the centre."""
    cols = np.arange(camera.cols, dtype=np.float32) + 0.5 - camera.cols / 2
    rows = np.arange(camera.rows, dtype=np.float32) + 0.5 - camera.rows / 2
    u = cols[None, :] * factor + (camera.cols / 2 - 0.5)
    v = rows[:, None] * factor + (camera.rows / 2 - 0.5)
    return u.astype(np.float32), v.astype(np.float32)


def _at(image: np.ndarray, rows: np.ndarray, cols: np.ndarray, clamp: bool) -> np.ndarray:
    """image[rows, cols] for integer index arrays; outside the image the edge value (clamp)
    or zero."""
    h, w = image.shape[:2]
    r, c = np.clip(rows, 0, h - 1), np.clip(cols, 0, w - 1)
    out = image[r, c]
    if clamp:
        return out
    inside = (rows == r) & (cols == c)
    return np.where(inside[..., None] if out.ndim == 3 else inside, out, 0).astype(image.dtype)


def _sample(image: np.ndarray, u: np.ndarray, v: np.ndarray, linear: bool,
            clamp: bool = False) -> np.ndarray:
    """Sample (H, W[, C]) ``image`` at float32 pixel coordinates (u = column, v = row; pixel
    centres at integers): bilinear or nearest (ties round up); outside the image zero, or the
    nearest edge pixel with ``clamp``."""
    if not linear:
        return _at(image, np.floor(v + 0.5).astype(np.int64), np.floor(u + 0.5).astype(np.int64),
                   clamp)
    c0, r0 = np.floor(u), np.floor(v)
    fu, fv = u - c0, v - r0
    if image.ndim == 3:
        fu, fv = fu[..., None], fv[..., None]
    c, r = c0.astype(np.int64), r0.astype(np.int64)
    top = _at(image, r, c, clamp) * (1 - fu) + _at(image, r, c + 1, clamp) * fu
    bottom = _at(image, r + 1, c, clamp) * (1 - fu) + _at(image, r + 1, c + 1, clamp) * fu
    return (top * (1 - fv) + bottom * fv).astype(image.dtype)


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
    h = np.ascontiguousarray(height, dtype=np.float32)
    z = np.full(h.shape, camera.offset, dtype=np.float32)
    for _ in range(CAMERA_ITERATIONS):
        u, v = _scaled_grid(camera, z / np.float32(camera.offset))
        z = np.float32(camera.offset) - _sample(h, u, v, linear=True)
    u, v = _scaled_grid(camera, z / np.float32(camera.offset))
    hit = _sample(mask, u, v, linear=False)
    n = _sample(np.asarray(normal, dtype=np.float32), u, v, linear=False)
    depth = np.where(hit, z, 0).astype(np.float32)
    return depth, np.where(hit[..., None], n, 0).astype(np.float32), hit


def gel_view(camera_map: np.ndarray, height: np.ndarray, camera: VirtualCamera) -> np.ndarray:
    """Sample a per-camera-pixel map (H, W[, C]) at each gel pixel's surface point (nearest).

    The inverse of :func:`camera_view`'s resampling: used to bring the dataset's normals onto
    the gel grid as training targets.
    """
    factor = np.float32(camera.offset) / (np.float32(camera.offset) - height.astype(np.float32))
    u, v = _scaled_grid(camera, factor)
    return _sample(np.asarray(camera_map, dtype=np.float32), u, v, linear=False, clamp=True)
