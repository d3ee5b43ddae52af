"""How far a point is from what the touches measured: weights that fade near contact points."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def touch_weight(tree: cKDTree, points: np.ndarray, near: float, far: float) -> np.ndarray:
    """(N,) float64 weights in [0, 1] of ``points`` (N, 3) metres: 0 within ``near`` metres of a
    contact point (``tree``), 1 from ``far`` on, linear between."""
    dist, _ = tree.query(points, k=1, distance_upper_bound=far)  # inf beyond far: weight 1
    return np.clip((dist - near) / max(far - near, 1e-12), 0.0, 1.0)
