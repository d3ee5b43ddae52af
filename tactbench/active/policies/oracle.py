"""``oracle``: a ceiling, not a method. It reads the ground truth, which no policy may.

Greedy on the true EMD drop: each candidate's contact patch is predicted from the true
surface (the dense surface samples within the sensor's footprint around where its line first
meets the object), and the policy takes the candidate whose patch most lowers the EMD between
the true surface and the union of the patches touched so far (``n_points`` samples each, exact
assignment). It bounds what choosing touches can do for the touch cloud; it is reported beside
the policies and never offered as one.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import trimesh
from scipy.optimize import linear_sum_assignment
from scipy.spatial.distance import cdist

from tactbench.active.policy import Step, untried


class OraclePolicy:
    """Greedy on the true EMD drop of the touched patches (reads the ground truth)."""

    name = "oracle"
    needs_truth = True
    batch = 1
    n_points = 256
    n_dense = 4096

    def __init__(self, truth: trimesh.Trimesh) -> None:
        self.truth = truth

    def reset(self, info: dict[str, Any], rng: np.random.Generator) -> None:
        from tactbench.contact.raycast import Scene

        scale = float(info["scale"])
        sensor = info["sensor"]
        mesh = trimesh.Trimesh(np.asarray(self.truth.vertices) / scale, self.truth.faces,
                               process=False)
        seed = int(rng.integers(2**31))
        self.target = trimesh.sample.sample_surface(mesh, self.n_points, seed=seed)[0]
        dense = trimesh.sample.sample_surface(mesh, self.n_dense, seed=seed + 1)[0]
        lines = np.asarray(info["candidates"], dtype=np.float64)
        hits = Scene(mesh).cast(lines[:, :3], lines[:, 3:])
        radius = 0.5 * min(sensor["rows"], sensor["cols"]) * sensor["pixel_size"] / scale
        reach = 2e-3 / scale  # the press and the gel's give, normalised
        self.patches: list[np.ndarray] = []
        for (start, move), t in zip(lines.reshape(-1, 2, 3), hits.t, strict=True):
            if not np.isfinite(t):
                self.patches.append(np.zeros(0, np.int64))
                continue
            rel = dense - (start + t * move)
            along = rel @ move
            side = np.linalg.norm(rel - along[:, None] * move, axis=1)
            self.patches.append(np.flatnonzero((side <= radius) & (np.abs(along) <= reach)))
        self.dense = dense

    def _emd(self, idx: np.ndarray) -> float:
        if not len(idx):
            return np.inf
        pts = self.dense[np.unique(idx)]
        pts = pts[np.linspace(0, len(pts) - 1, self.n_points).round().astype(int)]
        cost = cdist(self.target, pts)
        rows, cols = linear_sum_assignment(cost)
        return float(cost[rows, cols].mean())

    def choose(self, history: Sequence[Step], n: int) -> list[int]:
        free = untried(history, len(self.patches))
        have = [self.patches[s.candidate] for s in history if s.rejected is None]
        picks: list[int] = []
        for _ in range(min(n, int(free.sum()))):
            base = np.concatenate(have) if have else np.zeros(0, np.int64)
            scores = np.full(len(self.patches), np.inf)
            for i in np.flatnonzero(free):
                if len(self.patches[i]):
                    scores[i] = self._emd(np.concatenate([base, self.patches[i]]))
            i = int(np.argmin(np.where(free, scores, np.inf)))
            picks.append(i)
            free[i] = False
            have.append(self.patches[i])
        return picks
