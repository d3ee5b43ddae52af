"""Contact circles of ball presses, found from the image and the no-contact frame alone."""

from __future__ import annotations

import cv2
import numpy as np

from tactbench.errors import TactbenchError


def _kasa_fit(pts: np.ndarray) -> tuple[float, float, float]:
    a = np.column_stack([pts[:, 0], pts[:, 1], np.ones(len(pts))])
    rhs = -(pts[:, 0] ** 2 + pts[:, 1] ** 2)
    (d, e, f), *_ = np.linalg.lstsq(a, rhs, rcond=None)
    cx, cy = -d / 2.0, -e / 2.0
    return cx, cy, float(np.sqrt(max(cx * cx + cy * cy - f, 0.0)))


def _robust_fit(pts: np.ndarray, floor: float, min_points: int) -> tuple[float, float, float]:
    """Algebraic circle fit refitted twice without points further than max(``floor``, 3 robust
    sigmas) from the circle (stops when fewer than ``min_points`` would remain)."""
    cx, cy, r = _kasa_fit(pts)
    for _ in range(2):
        res = np.abs(np.hypot(pts[:, 0] - cx, pts[:, 1] - cy) - r)
        keep = res <= max(floor, 3.0 * 1.4826 * float(np.median(res)))
        if keep.sum() < min_points:
            break
        cx, cy, r = _kasa_fit(pts[keep])
    return cx, cy, r


def find_contact_circle(image: np.ndarray, background: np.ndarray) -> tuple[float, float, float]:
    """Locate the contact circle of a ball press.

    |image - background| (lightly smoothed, channel norm) is thresholded well above its robust
    noise level, the largest blob is kept and its outer contour (points on the image border
    left out) fitted with an algebraic circle, refitted twice without outlying points.

    Args:
        image, background: (H, W, 3) uint8 RGB press and no-contact frames.

    Returns:
        (cx, cy, r) in pixels: centre column, centre row, radius.

    Raises:
        TactbenchError: no contact blob or no usable contour.
    """
    if image.shape != background.shape or image.ndim != 3:
        raise TactbenchError(
            f"press image {image.shape} and background {background.shape} differ; "
            "give frames of the same sensor and size"
        )
    diff = cv2.GaussianBlur(image.astype(np.float32) - background.astype(np.float32), (0, 0), 1.0)
    mag = np.sqrt((diff * diff).sum(axis=2))
    med = float(np.median(mag))
    noise = 1.4826 * float(np.median(np.abs(mag - med)))
    mask = (mag > max(4.0, med + 8.0 * noise)).astype(np.uint8)
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if n < 2 or stats[1:, cv2.CC_STAT_AREA].max() < 20:
        raise TactbenchError("no contact blob differs from the background; check the press "
                             "image and that the background frame has no contact")
    blob = (labels == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))).astype(np.uint8)
    contours, _ = cv2.findContours(blob, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    pts = max(contours, key=len).reshape(-1, 2).astype(np.float64)
    h, w = mask.shape
    inner = (pts[:, 0] > 0) & (pts[:, 0] < w - 1) & (pts[:, 1] > 0) & (pts[:, 1] < h - 1)
    pts = pts[inner]
    if len(pts) < 8:
        raise TactbenchError("the contact blob has no usable outline (it fills the image or "
                             "sits on its border); press nearer the centre")
    cx, cy, r = _robust_fit(pts, floor=1.5, min_points=8)
    if not (r > 2.0 and -r < cx < w + r and -r < cy < h + r):
        raise TactbenchError(f"contact circle fit failed (centre {cx:.0f},{cy:.0f}, radius "
                             f"{r:.1f} px); check the press image")
    raw = image.astype(np.float32) - background.astype(np.float32)
    return _refine_circle(np.sqrt((raw * raw).sum(axis=2)), cx, cy, r)


def _refine_circle(mag: np.ndarray, cx: float, cy: float, r: float) -> tuple[float, float, float]:
    """Sub-pixel edge: along rays from the rough centre, where |change| falls to half way
    between its level just inside the rough edge and the level outside; robust circle fit."""
    h, w = mag.shape
    n_rays = max(64, int(2 * np.pi * r))
    theta = np.linspace(0.0, 2 * np.pi, n_rays, endpoint=False)
    t = np.arange(max(r - 6.0, 0.5 * r), r + 4.0, 0.25)
    px = (cx + np.cos(theta)[:, None] * t[None, :]).astype(np.float32)
    py = (cy + np.sin(theta)[:, None] * t[None, :]).astype(np.float32)
    ok = ((px >= 0) & (px <= w - 1) & (py >= 0) & (py <= h - 1)).all(axis=1)
    if ok.sum() < 16:
        return float(cx), float(cy), float(r)
    prof = cv2.remap(mag, px[ok], py[ok], cv2.INTER_LINEAR)
    inner = prof[:, t <= r - 1.0].max(axis=1)
    outer = np.median(prof[:, t >= r + 2.0], axis=1)
    half = 0.5 * (inner + outer)
    above = prof >= half[:, None]
    last = above.shape[1] - 1 - np.argmax(above[:, ::-1], axis=1)
    last = np.minimum(last, len(t) - 2)
    rows = np.arange(len(prof))
    v0, v1 = prof[rows, last], prof[rows, last + 1]
    frac = np.clip((v0 - half) / np.maximum(v0 - v1, 1e-6), 0.0, 1.0)
    edge = t[last] + frac * (t[1] - t[0])
    good = inner - outer > 8.0
    if good.sum() < 16:
        return float(cx), float(cy), float(r)
    pts = np.column_stack([cx + np.cos(theta[ok][good]) * edge[good],
                           cy + np.sin(theta[ok][good]) * edge[good]])
    ncx, ncy, nr = _robust_fit(pts, floor=0.75, min_points=16)
    return float(ncx), float(ncy), float(nr)
