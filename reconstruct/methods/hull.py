"""Reference baseline ``hull``: the convex hull of the contact points."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import ConvexHull, QhullError

from reconstruct.methods.base import BaseMethod, MethodConfig, ProgressCallback
from reconstruct.observations import TactileObservations
from tactbench.errors import TactbenchError


@dataclass(frozen=True)
class HullConfig(MethodConfig):
    """Settings of the hull baseline.

    max_points: contact points used (uniform subsample, seeded); the hull of a uniform subsample
        of dense contact patches is the same to well under a pixel.
    """

    max_points: int = 200_000

    def __post_init__(self) -> None:
        if self.max_points < 4:
            raise TactbenchError(f"hull setting max_points={self.max_points} is impossible: a "
                                 "hull needs at least 4 points")


class HullMethod(BaseMethod):
    """Convex hull of all contact points (honest lower bar; never sees the ground truth)."""

    name = "hull"
    config_cls = HullConfig

    def reconstruct(
        self,
        obs: TactileObservations,
        prompt: str,
        seed: int,
        config: HullConfig,
        progress: ProgressCallback | None = None,
    ) -> trimesh.Trimesh:
        pts, _ = obs.subsample(config.max_points, seed)
        return convex_hull(pts)


def convex_hull(points: np.ndarray) -> trimesh.Trimesh:
    """Outward-oriented convex hull mesh of (N, 3) points; ValueError if they span no volume."""
    if len(points) < 4:
        raise ValueError(f"convex hull needs at least 4 contact points, got {len(points)}")
    try:
        hull = ConvexHull(points)
    except QhullError:
        raise ValueError("contact points are coplanar or degenerate; no hull volume") from None
    simplices = hull.simplices.copy()
    tri = points[simplices]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    flip = np.einsum("ij,ij->i", cross, hull.equations[:, :3]) < 0  # qhull normals point out
    simplices[flip] = simplices[flip][:, ::-1]
    used, faces = np.unique(simplices, return_inverse=True)
    return trimesh.Trimesh(points[used], faces.reshape(-1, 3), process=False)
