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
