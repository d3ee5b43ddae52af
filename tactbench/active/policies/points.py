"""What a policy knows of the surface: the points its valid touches saw, in the normalised
frame, and where a candidate's approach line would land on a reconstruction."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from tactbench.active.policy import Step


def touched_points(history: Sequence[Step], sensor: dict[str, Any], scale: float,
                   stride: int = 8) -> np.ndarray:
    """(P, 3) normalised points of the contact patches seen so far: every ``stride``-th
    contact pixel's gel-plane position (within the press depth of the surface) through the
    touch's pose; the gel centre when the observation has no mask (image-only perception)."""
    rows, cols, px = int(sensor["rows"]), int(sensor["cols"]), float(sensor["pixel_size"])
    out = []
    for step in history:
        if step.rejected is not None:
            continue
        pose = np.asarray(step.observation["pose"], dtype=np.float64)
        mask = step.observation.get("mask")
        if mask is None:
            local = np.zeros((1, 2))
        else:
            r, c = np.nonzero(np.asarray(mask)[::stride, ::stride])
            local = np.column_stack([(c * stride + 0.5 - cols / 2) * px,
                                     (r * stride + 0.5 - rows / 2) * px])
            if not len(local):
                local = np.zeros((1, 2))
        pts = np.column_stack([local, np.zeros(len(local))]) @ pose[:3, :3].T + pose[:3, 3]
        out.append(pts / scale)
    return np.concatenate(out) if out else np.zeros((0, 3))


def hull_landings(points: np.ndarray, lines: np.ndarray) -> np.ndarray:
    """(N, 3) where each approach line (N, 6: entry point, unit direction) first meets the
    convex hull of ``points``; a line that misses it (or no hull yet) lands at its point
    closest to the points' centroid."""
    import trimesh

    from tactbench.contact.raycast import Scene

    start, move = lines[:, :3], lines[:, 3:]
    centre = points.mean(axis=0) if len(points) else np.zeros(3)
    landing = start + np.sum((centre - start) * move, axis=1, keepdims=True) * move
    if len(points) < 4 or np.linalg.matrix_rank(points - centre, tol=1e-6) < 3:
        return landing
    try:
        hull = trimesh.convex.convex_hull(points)
    except Exception:  # a degenerate hull (qhull): keep the centroid landings
        return landing
    hits = Scene(hull).cast(start, move)
    ok = np.isfinite(hits.t)
    landing[ok] = start[ok] + hits.t[ok, None] * move[ok]
    return landing
