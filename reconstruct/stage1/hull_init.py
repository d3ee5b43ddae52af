"""The convex hull of the contact points as a signed distance: stage 1's initial shape.

``init.kind = "hull"`` fits the field to it before the main loop (:func:`fit_hull`); with
``LossWeights.hull > 0`` it also stays a weak target where no touch is. The hull SDF is
``max_f (n_f . x + d_f)`` over the hull's faces (unit outward ``n_f``): exact inside the hull, a
lower bound outside it. Its sample points are drawn uniformly in the bound cube and around the
hull's surface; each gets a weight that is 0 within ``near`` of a contact point and rises
linearly to 1 at ``far``, so the hull never competes with a touch (e.g. a touched concavity the
hull bridges). World metres, float32.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from scipy.spatial import ConvexHull, QhullError, cKDTree
from torch import Tensor

from reconstruct.geometry import SceneBound, SDFField, sample_triangles, uniform_in_bound
from reconstruct.stage1.config import InitConfig, OptimiserConfig
from reconstruct.stage1.near_touches import touch_weight
from tactbench.errors import TactbenchError


@dataclass(frozen=True, eq=False)
class HullSDF:
    """Hull planes normals (F,3), offsets (F,), hull surface samples (S,3) and a KD-tree of
    (a subsample of) the contact points for the distance weights."""

    normals: Tensor
    offsets: Tensor
    surface: Tensor
    tree: cKDTree
    near: float
    far: float

    @classmethod
    def from_points(
        cls,
        points: np.ndarray,
        seed: int,
        near: float = 5e-3,
        far: float = 1.5e-2,
        max_points: int = 20000,
        surface_samples: int = 50000,
        merge: float = 1e-4,
        tree_points: int = 5000,
    ) -> HullSDF:
        """Hull of (a seeded subsample of) the contact points (N,3) metres.

        ``merge``: Qhull's centrum merge radius (option ``C``, metres): nearly coplanar facets
        of the dense touch patches merge, which cuts thousands of planes to ~100 and changes
        the hull SDF near the surface by ~0.02 mm on average (at most ~1.5 mm on the ci set).
        ``tree_points``: contact points kept for the distance weights.
        """
        rng = np.random.default_rng(seed)
        pts = np.asarray(points, dtype=np.float64)
        if len(pts) > max_points:
            pts = pts[np.sort(rng.choice(len(pts), max_points, replace=False))]
        try:
            hull = ConvexHull(pts, qhull_options=f"Qt C{merge:.6g}" if merge > 0 else "Qt")
        except (QhullError, ValueError):
            raise TactbenchError(
                "the contact points span no volume, so there is no hull to start from; use "
                "init.kind=sphere and losses.hull=0, or touches on several sides of the object"
            ) from None
        eq = np.unique(np.round(hull.equations, 9), axis=0)  # n . x + d <= 0 inside, |n| = 1
        samples, _ = sample_triangles(pts[hull.simplices], surface_samples, rng)
        keep = pts if len(pts) <= tree_points else pts[rng.choice(len(pts), tree_points,
                                                                   replace=False)]
        return cls(_f32(eq[:, :3]), _f32(eq[:, 3]), _f32(samples), cKDTree(keep), near, far)

    def sdf(self, x: Tensor) -> Tensor:
        """(M,3) -> (M,) hull signed distance (exact inside, lower bound outside), metres."""
        return (x @ self.normals.T + self.offsets).max(dim=1).values

    def weight(self, x: Tensor) -> Tensor:
        """(M,3) -> (M,) in [0, 1]: 0 within ``near`` of a contact point, 1 beyond ``far``."""
        w = touch_weight(self.tree, x.detach().double().numpy(), self.near, self.far)
        return torch.tensor(w, dtype=torch.float32)

    def sample(self, n: int, bound: SceneBound, noise: float, generator: torch.Generator
               ) -> Tensor:
        """(n,3) points: half uniform in the bound cube, half hull-surface samples plus
        Gaussian noise of std ``noise`` metres (seeded by ``generator``)."""
        half = n // 2
        idx = torch.randint(0, len(self.surface), (half,), generator=generator)
        around = self.surface[idx] + torch.randn(half, 3, generator=generator) * noise
        return torch.cat([uniform_in_bound(bound, n - half, generator), around])

    def loss(self, field: SDFField, x: Tensor, weighted: bool) -> Tensor:
        """Mean |field - hull| at ``x`` (M,3) in bound radii, weighted by :meth:`weight`
        when ``weighted``."""
        residual = (field.sdf(x) - self.sdf(x)).abs()
        if weighted:
            residual = self.weight(x) * residual
        return residual.mean() / field.bound.radius


def _f32(x: np.ndarray) -> Tensor:
    return torch.tensor(np.ascontiguousarray(x), dtype=torch.float32)


def hull_for(points: np.ndarray, init: InitConfig, hull_weight: float, seed: int
             ) -> HullSDF | None:
    """The hull of ``points`` when the config uses it (hull init or a hull term), else None."""
    if (init.kind == "hull" and init.steps) or hull_weight > 0:
        return HullSDF.from_points(points, seed, init.near, init.far)
    return None


def fit_hull(field: SDFField, hull: HullSDF, init: InitConfig, optimiser: OptimiserConfig,
             generator: torch.Generator) -> float:
    """``init.steps`` of L1 between the field and the hull SDF (bound radii), Adam with the
    optimiser's grid and MLP learning rates; returns the final loss."""
    opt = torch.optim.Adam(field.param_groups(optimiser.lr_grid, optimiser.lr_net), eps=1e-15,
                           fused=True)
    loss = torch.zeros(())
    for _ in range(init.steps):
        x = hull.sample(init.points, field.bound, init.noise, generator)
        loss = hull.loss(field, x, weighted=False)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    return float(loss.detach())
