"""Fit a Taxim-style calibration table from ball presses (real images or synthetic ones).

Each press of a ball of radius R shows a contact circle (centre c, radius a). A pixel at
distance r < a from c sees a gel slope ``mag = arcsin(r / R)`` rising towards the centre,
``dir = atan2(-(row - cy), -(col - cx))`` (the optics' convention), and the colour change
``image - background``. Changes are binned per (mag, dir) bin with their pixel positions and a
6-coefficient polynomial in pixel position is least-squares fitted per bin and channel.

A ball covers each bin with well under one pixel per press at GelSight-Mini resolution
(bin area ~ 0.36 sin(2 mag) px for R = 32 px and 120 bins), and the samples of one bin sit
at one offset from each press centre, so a bin alone rarely pins down six terms. Bins are
therefore fitted coarse to fine: the normal equations are pooled over Gaussian neighbourhoods
of the bin grid (``pool_sigmas`` bins; periodic in direction), and each level's solution is
shrunk towards the next coarser one with the weight of ``prior_samples`` samples spread over
the image. A well-sampled bin follows its own data; a sparse one keeps the local constant
term and borrows the spatial shape from its neighbours. Bins never seen even at the coarsest
level (slopes outside the data) copy the nearest fitted bin (distance-transform indices).
Synthetic tests (gelsight-mini, 120 bins): held-out error ~1.0 grey level with 20 presses,
~0.7 with 30, ~0.6 with 60; use 30 or more.
"""

from __future__ import annotations

import json
from collections.abc import Sequence

import cv2
import numpy as np
from scipy import ndimage

from tactbench.errors import TactbenchError
from tactbench.sensor.calibration import CalibrationTable, poly_rescale_matrix
from tactbench.sensor.circles import find_contact_circle
from tactbench.sensor.optics import angle_bins
from tactbench.sensor.physical import PhysicalGelModel, ball_press_height, render_physical
from tactbench.sensor.presets import SensorSpec

POOL_SIGMAS = (0.0, 1.0, 2.0, 4.0, 8.0)
# Settings for real press sets, chosen by 5-fold cross-validation on the training presses of
# the real GelSight R1.5 set (docs/real-sensors.md): the position terms shrunk 100x harder, a
# smoother background.
REAL_FIT = {"prior_samples": 8.0, "spatial_weight": 100.0, "background_sigma_px": 4.0}
_PAIRS = [(a, b) for a in range(6) for b in range(a, 6)]


def _samples(image: np.ndarray, background: np.ndarray, circle: tuple[float, float, float],
             radius_px: float, edge_margin_px: float, bins: int):
    cx, cy, rc = circle
    rows, cols = background.shape[:2]
    lim = min(rc - edge_margin_px, radius_px)
    r0, r1 = max(int(cy - lim) - 1, 0), min(int(cy + lim) + 2, rows)
    c0, c1 = max(int(cx - lim) - 1, 0), min(int(cx + lim) + 2, cols)
    yy, xx = np.mgrid[r0:r1, c0:c1]
    dx, dy = xx - cx, yy - cy
    dist = np.hypot(dx, dy)
    inside = dist < lim
    mag = np.arcsin(np.clip(dist[inside] / radius_px, 0.0, 1.0))
    i, j = angle_bins(mag, np.arctan2(-dy[inside], -dx[inside]), bins)
    change = image[r0:r1, c0:c1][inside].astype(np.float64) - background[r0:r1, c0:c1][inside]
    return i * bins + j, xx[inside], yy[inside], change


def _gel_samples(image: np.ndarray, background: np.ndarray, gel: np.ndarray, pixel_size: float,
                 bins: int, circle: tuple[float, float, float]):
    """Samples of the sloped pixels inside the contact circle at the bins the optics computes
    from the rendered gel's central differences (``lookup.add_lookup_change``), so that the
    fit sees the slopes the renderer will look up (the last blur softens the contact edge).
    Pixels in the first bin's ramp are left out."""
    h = np.asarray(gel, dtype=np.float64) / pixel_size
    rows, cols = h.shape
    rr, cc = np.clip(np.arange(rows), 1, rows - 2), np.clip(np.arange(cols), 1, cols - 2)
    gy = 0.5 * (h[rr + 1][:, cc] - h[rr - 1][:, cc])
    gx = 0.5 * (h[rr][:, cc + 1] - h[rr][:, cc - 1])
    t = np.hypot(gx, gy)
    yy, xx = np.mgrid[0:rows, 0:cols]
    inside = np.hypot(xx - circle[0], yy - circle[1]) < circle[2]
    use = inside & (t > np.tan(0.25 * np.pi / (bins - 1)))  # the ramp's full-weight part
    i, j = angle_bins(np.arctan(t[use]), np.arctan2(gy[use], gx[use]), bins)
    yy, xx = np.nonzero(use)
    change = image[use].astype(np.float64) - background[use]
    return i * bins + j, xx, yy, change


def _normal_equations(idx, basis, values, bins):
    n = bins * bins
    cols = [np.bincount(idx, basis[:, a] * basis[:, b], n) for a, b in _PAIRS]
    cols += [np.bincount(idx, basis[:, a] * values[:, c], n) for a in range(6) for c in range(3)]
    cols.append(np.bincount(idx, None, n).astype(np.float64))
    return np.stack(cols, axis=1).reshape(bins, bins, -1)


def _centre_weight(sigma: float, truncate: float = 3.0) -> float:
    """Weight of a bin's own samples in scipy's 2-D Gaussian filter of this sigma."""
    if sigma == 0:
        return 1.0
    radius = int(truncate * sigma + 0.5)
    x = np.arange(-radius, radius + 1)
    return float(1.0 / np.exp(-0.5 * (x / sigma) ** 2).sum()) ** 2


def _solve_with_prior(stack: np.ndarray, prior: np.ndarray, strength: float,
                      smooth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-bin least squares shrunk towards ``prior`` (bins^2, 6, 3).

    Minimises sum (v - b.w)^2 + strength * (w - prior)^T S (w - prior) with S the Gram matrix
    of the basis over the whole image (plus the spatial weight, see ``fit_calibration``): the
    penalty is ``strength`` times the mean squared difference of the two intensity functions
    over the image, i.e. the prior counts as ``strength`` samples spread evenly over it.
    """
    flat = stack.reshape(-1, stack.shape[-1])
    gram = np.empty((len(flat), 6, 6))
    for k, (a, b) in enumerate(_PAIRS):
        gram[:, a, b] = gram[:, b, a] = flat[:, k]
    rhs = flat[:, len(_PAIRS):len(_PAIRS) + 18].reshape(-1, 6, 3)
    lhs = gram + strength * smooth
    return np.linalg.solve(lhs, rhs + strength * (smooth @ prior)), flat[:, -1]


def _press_samples(images: Sequence[np.ndarray], bg: np.ndarray, bg_f: np.ndarray,
                   circles: Sequence[tuple[float, float, float]] | None, radius_px: float,
                   edge_margin_px: float, bins: int, gels: Sequence[np.ndarray] | None = None,
                   pixel_size: float = 1.0
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(bin index, x, y, colour difference) of the usable contact pixels of every press."""
    parts = []
    for k, img in enumerate(images):
        img = np.asarray(img)
        if img.shape != bg.shape:
            raise TactbenchError(f"press image {k} is {img.shape}, background is {bg.shape}; "
                                 "use frames of one sensor")
        try:
            circle = circles[k] if circles is not None else find_contact_circle(img, bg)
        except TactbenchError as err:
            raise TactbenchError(f"press image {k}: {err}") from None
        if gels is None:
            parts.append(_samples(img, bg_f, circle, radius_px, edge_margin_px, bins))
        else:
            parts.append(_gel_samples(img, bg_f, gels[k], pixel_size, bins, circle))
    idx = np.concatenate([p[0] for p in parts])
    if idx.size < 100:
        raise TactbenchError(f"only {idx.size} contact pixels in {len(images)} images; press "
                             "deeper or give more images")
    x = np.concatenate([p[1] for p in parts]).astype(np.float64)
    y = np.concatenate([p[2] for p in parts]).astype(np.float64)
    return idx, x, y, np.concatenate([p[3] for p in parts])


def _fill_nearest(coef: np.ndarray, filled: np.ndarray, bins: int) -> np.ndarray:
    """Unfitted bins copy their nearest fitted bin (periodic along direction: tiled thrice)."""
    tiled = np.tile(~filled.reshape(bins, bins), (1, 3))
    _, (ii, jj) = ndimage.distance_transform_edt(tiled, return_indices=True)
    src = ii[:, bins:2 * bins] * bins + jj[:, bins:2 * bins] % bins
    return coef[src.ravel()]


def fit_calibration(images: Sequence[np.ndarray], background: np.ndarray, ball_radius_m: float,
                    sensor: SensorSpec, bins: int = 120, *,
                    circles: Sequence[tuple[float, float, float]] | None = None,
                    edge_margin_px: float = 1.0, background_sigma_px: float = 1.5,
                    prior_samples: float = 8.0, spatial_weight: float = 0.0,
                    pool_sigmas: Sequence[float] = POOL_SIGMAS,
                    gels: Sequence[np.ndarray] | None = None) -> CalibrationTable:
    """Fit a lookup table from ball-press images.

    Args:
        images: K (H, W, 3) uint8 RGB press frames at the sensor's size.
        background: (H, W, 3) uint8 RGB no-contact frame; smoothed with a Gaussian of sigma
            ``background_sigma_px`` (0 = raw) to drop camera noise; the table stores it.
        ball_radius_m: radius of the pressed ball, metres.
        sensor: sensor geometry (pixel size).
        bins: table bins per angle (Taxim: 125, 120 for GelSight R1.5).
        circles: known (cx, cy, r) per image; found with :func:`find_contact_circle` if None.
        edge_margin_px: pixels within this distance of the circle edge are not used.
        gels: the presses' rendered gels (K, H, W) metres: the pixels inside each circle are
            binned by the slope the optics will compute from the gel (``_gel_samples``); None:
            by the ball's exact slope.
        prior_samples, pool_sigmas: the multi-scale shrinkage (see the module doc).
        spatial_weight: extra shrinkage of the five position terms (x^2, y^2, xy, x, y), as a
            multiple of their own image variance: a bin's constant follows its data, its
            spatial shape the pooled neighbourhood's. Real presses sample each bin at one spot
            per press, so the shape is otherwise fitted to a few spots (``REAL_FIT``).

    Returns:
        The table; ``meta`` holds ``fit_rmse`` (grey levels over all samples), sample counts
        and how many bins copied their nearest fitted bin.
    """
    rows, cols = sensor.rows, sensor.cols
    bg = np.asarray(background)
    if bg.shape != (rows, cols, 3):
        raise TactbenchError(f"background is {bg.shape}, sensor {sensor.name} needs "
                             f"({rows}, {cols}, 3); pick the matching --sensor")
    if len(images) == 0:
        raise TactbenchError("no press images given; give at least 10 ball presses")
    bg_f = bg.astype(np.float32)
    if background_sigma_px > 0:
        bg_f = cv2.GaussianBlur(bg_f, (0, 0), background_sigma_px)
    radius_px = ball_radius_m / sensor.pixel_size
    idx, x, y, values = _press_samples(images, bg, bg_f, circles, radius_px, edge_margin_px,
                                       bins, gels, sensor.pixel_size)
    # Centred, scaled coordinates keep the normal equations well conditioned.
    s = 0.5 * max(rows, cols)
    u, v = (x - 0.5 * cols) / s, (y - 0.5 * rows) / s
    basis = np.stack([u * u, v * v, u * v, u, v, np.ones_like(u)], axis=1)
    stack = _normal_equations(idx, basis, values, bins)

    yy, xx = np.mgrid[0:rows:4, 0:cols:4]  # the basis over the image (every 4th pixel)
    gu, gv = (xx.ravel() + 0.5 - 0.5 * cols) / s, (yy.ravel() + 0.5 - 0.5 * rows) / s
    grid = np.stack([gu * gu, gv * gv, gu * gv, gu, gv, np.ones_like(gu)], axis=1)
    smooth = grid.T @ grid / len(grid)
    smooth[range(5), range(5)] *= 1.0 + spatial_weight
    coef = np.zeros((bins * bins, 6, 3))
    for sigma in sorted(pool_sigmas, reverse=True):  # coarse to fine, each the next's prior
        pooled = stack if sigma == 0 else ndimage.gaussian_filter(
            stack, (sigma, sigma, 0), mode=("constant", "wrap", "constant"), truncate=3.0)
        coef, count = _solve_with_prior(pooled / _centre_weight(sigma), coef, prior_samples,
                                        smooth)
        if sigma == max(pool_sigmas):  # data must outweigh the zero prior of the top level
            filled = count >= prior_samples
    if not filled.any():
        raise TactbenchError("no calibration bin could be fitted; give more press images")
    if not filled.all():
        coef = _fill_nearest(coef, filled, bins)

    pred = np.einsum("nk,nkc->nc", basis, coef[idx])
    rmse = float(np.sqrt(np.mean((pred - values) ** 2)))
    m = poly_rescale_matrix(1.0 / s, -0.5 * cols / s, 1.0 / s, -0.5 * rows / s)
    raw = np.einsum("ij,njc->nci", m, coef).reshape(bins, bins, 3, 6)
    meta = {"source": "ball-press fit", "n_images": len(images), "n_samples": int(idx.size),
            "ball_radius_m": float(ball_radius_m), "fit_rmse": round(rmse, 4),
            "bins_filled_nearest": int((~filled).sum()), "prior_samples": prior_samples,
            "spatial_weight": float(spatial_weight),
            "background_sigma_px": float(background_sigma_px)}
    return CalibrationTable(bins, raw.astype(np.float32), rows, cols, bg_f, sensor.name, meta)


def random_presses(sensor: SensorSpec, n: int, rng: np.random.Generator, radius_m: float = 2e-3,
                   depth_range: tuple[float, float] = (0.5e-3, 2.0e-3)) -> list[tuple]:
    """n random ball presses (cx, cy, depth) with the whole contact circle inside the image;
    depths uniform in ``depth_range``, capped at the ball's radius (its equator)."""
    hi = min(depth_range[1], radius_m)
    lo = min(depth_range[0], 0.5 * hi)
    presses = []
    for _ in range(n):
        depth = float(rng.uniform(lo, hi))
        a = np.sqrt(2 * radius_m * depth - depth * depth) / sensor.pixel_size + 3
        cx = float(rng.uniform(a, sensor.cols - 1 - a))
        cy = float(rng.uniform(a, sensor.rows - 1 - a))
        presses.append((cx, cy, depth))
    return presses


def heldout_error(table: CalibrationTable, sensor: SensorSpec, model: PhysicalGelModel,
                  n: int = 10, seed: int = 1, radius_m: float = 2e-3) -> dict:
    """Mean absolute error (grey levels) of render_tactile against the noise-free physical model
    over the contact pixels of n random ball presses; also that of a zero (untrained) table."""
    from tactbench.sensor.optics import OpticsConfig, render_tactile

    rng = np.random.default_rng(seed)
    errs, zero = [], []
    for cx, cy, depth in random_presses(sensor, n, rng, radius_m):
        h = ball_press_height(sensor, (cx, cy), radius_m, depth)
        ref = render_physical(h, sensor, model, None).astype(np.float64)
        sim = render_tactile(h, table, sensor, OpticsConfig(noise_std=0.0), None)
        inside = h > 0
        errs.append(np.abs(sim[inside] - ref[inside]).mean())
        zero.append(np.abs(np.rint(table.background[inside]) - ref[inside]).mean())
    return {"mae": float(np.mean(errs)), "mae_max": float(np.max(errs)),
            "mae_zero_table": float(np.mean(zero))}


def synthetic_calibration(sensor: SensorSpec, n_images: int = 60, seed: int = 0,
                          model: PhysicalGelModel | None = None, *, bins: int = 120,
                          ball_radius_m: float = 2e-3) -> tuple[CalibrationTable, dict]:
    """Calibrate from ball presses rendered with the physical model.

    Renders ``n_images`` presses of a 4 mm ball (random centres with the contact inside the
    image, depths uniform in 0.5-2.0 mm) and a no-contact frame, all with camera noise, finds
    the circles and fits the table. Returns the table and a report (images, bins, fit RMSE,
    circle-detection errors against the true circles).
    """
    if n_images < 10:
        raise TactbenchError(f"{n_images} synthetic presses are too few; use at least 10")
    model = PhysicalGelModel() if model is None else model
    rng = np.random.default_rng(seed)
    presses = random_presses(sensor, n_images, rng, ball_radius_m)
    background = render_physical(np.zeros((sensor.rows, sensor.cols)), sensor, model, rng)
    images, truth = [], []
    for cx, cy, depth in presses:
        h = ball_press_height(sensor, (cx, cy), ball_radius_m, depth)
        images.append(render_physical(h, sensor, model, rng))
        a = np.sqrt(2 * ball_radius_m * depth - depth ** 2) / sensor.pixel_size
        truth.append((cx, cy, a))
    found = [find_contact_circle(img, background) for img in images]
    table = fit_calibration(images, background, ball_radius_m, sensor, bins,
                            circles=found)
    err = np.array(found) - np.array(truth)
    report = {"n_images": n_images, "bins": bins, "fit_rmse": table.meta["fit_rmse"],
              "centre_err_px_max": round(float(np.hypot(err[:, 0], err[:, 1]).max()), 3),
              "radius_err_px_mean": round(float(err[:, 2].mean()), 3)}
    meta = {**table.meta, "source": "synthetic", "seed": seed,
            "physical_model": json.dumps(model.to_dict())}
    table = CalibrationTable(table.bins, table.coeffs, table.rows, table.cols,
                             table.background, table.sensor, meta)
    return table, report
