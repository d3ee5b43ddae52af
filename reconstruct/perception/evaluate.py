"""Accuracy of a perception against a dataset's oracle maps (``tactbench perception eval``).

Per touch: depth MAE (micrometres) and median normal angle error (degrees) on the camera pixels
that both the truth and the perception call contact (a missed or extra pixel counts in the
IoU, not twice), mask IoU on the gel grid against the stored ``mask``, and the wall time of the
perception per image (network or MLP + Poisson, and the camera view).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from reconstruct.perception import perceive_camera
from tactbench.dataset import TouchSet


def touch_scores(name: str, touches: TouchSet, sensor: dict[str, Any]) -> dict[str, np.ndarray]:
    """Arrays (K,) ``depth_mae_um``, ``normal_deg``, ``iou`` and the scalar ``ms_per_image``."""
    start = time.perf_counter()
    depth, normal, mask, geo = perceive_camera(name, touches.rgb, touches.no_contact, sensor)
    ms = (time.perf_counter() - start) * 1e3 / max(len(touches), 1)
    k = len(touches)
    mae, angle, iou = np.full(k, np.nan), np.full(k, np.nan), np.zeros(k)
    for i in range(k):
        both = mask[i] & (touches.depth[i] > 0)
        if both.any():
            mae[i] = np.abs(depth[i][both] - touches.depth[i][both]).mean() * 1e6
            cos = (normal[i][both] * touches.normal[i][both]).sum(-1)
            angle[i] = np.degrees(np.arccos(np.clip(np.median(cos), -1.0, 1.0)))
        union = (geo.mask[i] | touches.mask[i]).sum()
        iou[i] = (geo.mask[i] & touches.mask[i]).sum() / union if union else 1.0
    return {"depth_mae_um": mae, "normal_deg": angle, "iou": iou,
            "ms_per_image": np.float64(ms)}


CAP_FRACTION = 0.85  # ball-cap depth is scored inside this fraction of the contact radius


def press_scores(name: str, touches: TouchSet, sensor: dict[str, Any],
                 circles: np.ndarray) -> dict[str, np.ndarray]:
    """Per ball press: ``depth_rmse_mm`` of the perceived gel indentation against the exact
    cap inside ``CAP_FRACTION`` of the contact radius, ``peak_rel_err`` (|perceived peak -
    press depth| / press depth), ``normal_deg`` (median, camera pixels both call contact) and
    the scalar ``ms_per_image``. ``circles`` (K, 3) are the presses' (cx, cy, a), pixels."""
    start = time.perf_counter()
    depth, normal, mask, geo = perceive_camera(name, touches.rgb, touches.no_contact, sensor)
    ms = (time.perf_counter() - start) * 1e3 / max(len(touches), 1)
    k = len(touches)
    rmse, peak, angle = np.full(k, np.nan), np.full(k, np.nan), np.full(k, np.nan)
    rows, cols = touches.height.shape[1:]
    yy, xx = np.mgrid[0:rows, 0:cols]
    for i, (cx, cy, a) in enumerate(np.asarray(circles, dtype=np.float64)):
        inner = np.hypot(xx - cx, yy - cy) < CAP_FRACTION * a
        diff = geo.height[i][inner].astype(np.float64) - touches.height[i][inner]
        rmse[i] = np.sqrt(np.mean(diff * diff)) * 1e3
        press = float(touches.press_depth[i])
        peak[i] = abs(float(geo.height[i].max()) - press) / press
        both = mask[i] & (touches.depth[i] > 0)
        if both.any():
            cos = (normal[i][both] * touches.normal[i][both]).sum(-1)
            angle[i] = np.degrees(np.arccos(np.clip(np.median(cos), -1.0, 1.0)))
    return {"depth_rmse_mm": rmse, "peak_rel_err": peak, "normal_deg": angle,
            "ms_per_image": np.float64(ms)}
