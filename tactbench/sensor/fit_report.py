"""How well a calibration reproduces real presses: each press re-simulated and compared.

A press with contact circle (cx, cy, a) of a ball of radius R is simulated as ``generate`` would
simulate it: the ball cap at that centre, pressed ``R - sqrt(R^2 - a^2)`` deep (the depth at
which the undeformed gel plane cuts the ball in a circle of radius a), through the gel
deformation and the lookup optics without camera noise. The mean absolute grey error
(over pixels and channels) against the real image is reported in three regions:

- ``contact``: r < a, where the gel takes the ball's shape;
- ``ring``: a <= r < 2a, the gel's fall-off and the shadows around the contact;
- ``image``: every pixel (also the background frame's own mismatch).

Near a = R the depth is fixed poorly by the radius: dd/da = a / sqrt(R^2 - a^2).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from tactbench.errors import TactbenchError
from tactbench.sensor.calibrate import REAL_FIT, fit_calibration
from tactbench.sensor.calibration import CalibrationTable
from tactbench.sensor.deformation import (
    KERNEL_SCALE_KEY,
    DeformationConfig,
    calibrated_deformation,
    deform_gel,
    scale_kernels,
)
from tactbench.sensor.optics import OpticsConfig, render_tactile
from tactbench.sensor.physical import ball_press_height
from tactbench.sensor.presets import SensorSpec
from tactbench.sensor.press_sets import PressSet, split_presses
from tactbench.sensor.shadow_table import ShadowTable

REGIONS = ("contact", "ring", "image")
KERNEL_SCALES = (0.25, 0.35, 0.5, 0.7, 1.0)  # candidates of fit_kernel_scale
RADIUS_FACTORS = (0.85, 0.875, 0.9, 0.925, 0.95, 1.0, 1.05, 1.1)  # of measure_ball_radius
NOISE_FREE = OpticsConfig(noise_std=0.0)


@dataclass(frozen=True)
class Ball:
    """The pressed ball: radius in metres, and the sensor it was pressed into."""

    radius: float
    sensor: SensorSpec

    def depth(self, a_px: float) -> float:
        """Press depth (m) whose contact circle has radius ``a_px`` pixels (a capped at R)."""
        a = min(a_px * self.sensor.pixel_size, self.radius)
        return float(self.radius - np.sqrt(self.radius**2 - a * a))

    def depth_per_pixel(self, a_px: float) -> float:
        """How far (m) one pixel of error in the contact radius moves the depth; inf at and
        past the ball's equator (a >= R), where the radius does not fix the depth."""
        a = a_px * self.sensor.pixel_size
        if a >= self.radius:
            return float("inf")
        return float(a / np.sqrt(self.radius**2 - a * a) * self.sensor.pixel_size)

    def height(self, circle: Sequence[float]) -> tuple[np.ndarray, float]:
        """The ball cap's indentation (H, W) float32 m and the press depth of ``circle``."""
        cx, cy, a = circle
        depth = self.depth(a)
        return ball_press_height(self.sensor, (cx, cy), self.radius, depth), depth


def render_press(circle: Sequence[float], table: CalibrationTable, ball: Ball,
                 deformation: DeformationConfig) -> np.ndarray:
    """(H, W, 3) uint8 noise-free simulated image of a press with ``circle``."""
    height, depth = ball.height(circle)
    return render_tactile(deform_gel(height, depth, deformation), table, ball.sensor,
                          NOISE_FREE, None, height > deformation.contact_scale * depth)


def region_errors(sim: np.ndarray, real: np.ndarray, circle: Sequence[float]) -> dict:
    """Mean absolute grey error of ``sim`` against ``real`` per region (see module doc)."""
    cx, cy, a = circle
    err = np.abs(sim.astype(np.float32) - real.astype(np.float32)).mean(axis=-1)
    yy, xx = np.mgrid[0:err.shape[0], 0:err.shape[1]]
    r = np.hypot(xx - cx, yy - cy)
    regions = {"contact": r < a, "ring": (r >= a) & (r < 2 * a)}
    out = {k: float(err[m].mean()) if m.any() else float("nan") for k, m in regions.items()}
    out["image"] = float(err.mean())
    return out


def score_presses(presses: PressSet, table: CalibrationTable, ball: Ball,
                  deformation: DeformationConfig) -> dict:
    """Mean region errors over ``presses`` and the per-press list (``per_press``)."""
    per = [region_errors(render_press(c, table, ball, deformation), img, c)
           for img, c in zip(presses.images, presses.circles, strict=True)]
    mean = {k: round(float(np.nanmean([p[k] for p in per])), 3) for k in REGIONS}
    return {**mean, "per_press": [{"name": n, **{k: round(p[k], 3) for k in REGIONS}}
                                  for n, p in zip(presses.names, per, strict=True)]}


def press_gels(presses: PressSet, ball: Ball, deformation: DeformationConfig) -> np.ndarray:
    """(K, H, W) float32 modelled gel surfaces of the presses: each ball cap through
    ``deformation`` (for real presses, our best estimate of the gel's shape around the ball)."""
    return np.stack([deform_gel(*ball.height(c), deformation) for c in presses.circles])


def fit_table(presses: PressSet, ball: Ball, bins: int, deformation: DeformationConfig
              ) -> CalibrationTable:
    """A table fitted to ``presses`` through ``deformation``: each contact pixel is binned by
    the slope the optics will compute from the deformed gel (``fit_calibration(gels=...)``)."""
    gels = list(press_gels(presses, ball, deformation))
    return fit_calibration(list(presses.images), presses.background, ball.radius, ball.sensor,
                           bins, circles=[tuple(c) for c in presses.circles], gels=gels,
                           **REAL_FIT)


def fit_kernel_scale(presses: PressSet, ball: Ball, bins: int,
                     scales: Sequence[float] = KERNEL_SCALES, shadows: ShadowTable | None = None
                     ) -> tuple[float, dict[float, float], CalibrationTable]:
    """The deformation kernel scale whose fitted table reproduces the training ``presses``
    with the least mean (contact + ring) error, rendered with ``shadows``; that error per
    candidate; the table (carrying ``shadows``)."""
    errors, tables = {}, {}
    for s in scales:
        deformation = scale_kernels(DeformationConfig(), s)
        tables[float(s)] = replace(fit_table(presses, ball, bins, deformation), shadows=shadows)
        score = score_presses(presses, tables[float(s)], ball, deformation)
        errors[float(s)] = round(score["contact"] + score["ring"], 3)
    best = min(errors, key=errors.get)
    return best, errors, tables[best]


def with_background(table: CalibrationTable, like: CalibrationTable) -> CalibrationTable:
    """``table`` rendering on the background and with the shadows of ``like`` (a Taxim table
    has neither of its own: it gets ours, so that only the lookups differ)."""
    return replace(table, background=like.background, shadows=like.shadows)


def compare_tables(heldout: PressSet, tables: dict[str, CalibrationTable], ball: Ball,
                   deformation: DeformationConfig) -> dict:
    """``{"heldout": names, name: scores, ...}`` for each table on the same held-out presses
    and the same deformed gels."""
    report: dict = {"heldout": list(heldout.names)}
    for name, table in tables.items():
        report[name] = score_presses(heldout, table, ball, deformation)
    return report


def measure_ball_radius(train: PressSet, nominal: Ball, bins: int = 125,
                        factors: Sequence[float] = RADIUS_FACTORS, folds: int = 5
                        ) -> tuple[float, dict[float, float]]:
    """The ball radius (m) that the training presses' images agree with best, and the
    cross-validated mean (contact + ring) error of each candidate ``nominal x factor``.

    A wrong radius assigns wrong slopes to the pixels, so presses of other sizes disagree on
    each bin's colour and the error on presses left out of the fit grows. The deformation's
    kernel scale is held at 0.5 during the search.
    """
    if len(train) < folds + 1:
        raise TactbenchError(f"measuring the ball radius needs more than {folds} training "
                             f"presses, got {len(train)}; give --ball-radius")
    deformation = scale_kernels(DeformationConfig(), 0.5)
    parts = np.array_split(np.arange(len(train)), folds)
    errors = {}
    for f in factors:
        ball = Ball(nominal.radius * f, nominal.sensor)
        scores = []
        for part in parts:
            rest = np.setdiff1d(np.arange(len(train)), part)
            table = fit_table(train.subset(rest), ball, bins, deformation)
            s = score_presses(train.subset(part), table, ball, deformation)
            scores.append(s["contact"] + s["ring"])
        errors[round(ball.radius, 7)] = round(float(np.mean(scores)), 3)
    return min(errors, key=errors.get), errors


def calibrate_press_set(presses: PressSet, ball: Ball, *, holdout: float = 0.2, seed: int = 0,
                        bins: int = 125, taxim: CalibrationTable | None = None,
                        measure_radius: bool = False, shadows: ShadowTable | None = None
                        ) -> tuple[CalibrationTable, dict]:
    """Fit a table (and the deformation's kernel scale) on the training presses and score it,
    and ``taxim`` if given, on the held-out ones.

    The held-out presses are a seeded ``holdout`` fraction (``split_presses``), chosen before
    anything is fitted. With ``measure_radius`` the ball radius is measured from the training
    presses first (``measure_ball_radius``, around ``ball.radius``). A measured ``shadows``
    table is kept with the table when it lowers the training presses' error. Returns the table
    (its meta records the split, the radius, the kernel scale and the held-out errors) and the
    report: ``train``/``heldout`` names, ``ball_radius``, ``kernel_scale`` with the training
    error of each candidate, ``shadows`` and ``ours`` / ``taxim`` scores (the same shadows for
    both; ``ours_no_shadows`` beside them when shadows were offered).
    """
    train_idx, held_idx = split_presses(len(presses), holdout, seed)
    train, heldout = presses.subset(train_idx), presses.subset(held_idx)
    report: dict = {"train": list(train.names), "heldout": list(heldout.names),
                    "holdout": holdout, "seed": seed}
    if measure_radius:
        radius, errors = measure_ball_radius(train, ball, bins)
        ball = Ball(radius, ball.sensor)
        report["ball_radius_cv_error"] = errors
    report["ball_radius"] = ball.radius
    scale, errors, table = fit_kernel_scale(train, ball, bins)
    if shadows is not None:  # kept when the best shadowed fit beats the best plain one
        s_scale, s_errors, s_table = fit_kernel_scale(train, ball, bins, shadows=shadows)
        keep = min(s_errors.values()) < min(errors.values())
        report["shadows"] = {"kept": keep, "train_error": {
            "without": min(errors.values()), "with": min(s_errors.values())}}
        if keep:
            scale, errors, table = s_scale, s_errors, s_table
    report.update({"kernel_scale": scale, "kernel_scale_train_error": errors})
    meta = {**table.meta, "source": f"real ball presses: {presses.source}",
            KERNEL_SCALE_KEY: scale, "n_heldout": len(heldout), "holdout_seed": seed}
    deformation = calibrated_deformation(DeformationConfig(), meta)
    if shadows is not None:
        meta["shadows"] = "taxim shadow table" if table.shadows is not None else "none"
    if len(heldout):
        tables = {"ours": table}
        if shadows is not None:
            tables["ours_no_shadows"] = replace(table, shadows=None)
        if taxim is not None:
            tables["taxim"] = with_background(taxim, table)
        report.update(compare_tables(heldout, tables, ball, deformation))
        meta.update({f"heldout_{k}": report["ours"][k] for k in REGIONS})
    return replace(table, meta=meta), report


def format_report(report: dict) -> str:
    """The report's mean errors as a Markdown table (one row per table)."""
    lines = [f"held-out presses: {len(report['heldout'])} "
             f"({', '.join(report['heldout'][:6])}{', ...' if len(report['heldout']) > 6 else ''})",
             "", "| table | contact | ring (a-2a) | image |", "|---|---|---|---|"]
    for name, scores in report.items():
        if isinstance(scores, dict) and "contact" in scores:
            lines.append(f"| {name} | {scores['contact']:.2f} | {scores['ring']:.2f} | "
                         f"{scores['image']:.2f} |")
    lines.append("mean absolute error, grey levels (0-255), per pixel and channel")
    return "\n".join(lines)


__all__ = ["KERNEL_SCALES", "KERNEL_SCALE_KEY", "REGIONS", "Ball", "calibrate_press_set",
           "compare_tables", "fit_kernel_scale", "fit_table", "format_report",
           "measure_ball_radius", "press_gels", "region_errors", "render_press", "score_presses",
           "with_background"]
