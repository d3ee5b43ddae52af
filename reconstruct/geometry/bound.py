"""SceneBound: the region a reconstruction works in, estimated from the touches only.

The bound is a sphere (centre, radius) in world metres; the neural field works in the unit
cube ``[-1, 1]^3`` that circumscribes it (cube of half-size ``radius`` around ``centre``), so
``u = (x - centre) / radius``. It is never derived from the ground-truth mesh.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TypeVar

import numpy as np
import torch

from tactbench.errors import TactbenchError

ArrayLike = TypeVar("ArrayLike", np.ndarray, torch.Tensor)


@dataclass(frozen=True, eq=False)
class SceneBound:
    """A bounding sphere in world metres.

    centre: (3,) float64 metres; radius: metres (> 0). The field's unit cube is
    ``centre +- radius`` along each world axis.
    """

    centre: np.ndarray
    radius: float

    def __post_init__(self) -> None:
        c = np.asarray(self.centre, dtype=np.float64).reshape(-1).copy()
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise TactbenchError(
                f"scene bound centre must be 3 finite numbers, got {self.centre!r}; "
                "pass a (3,) array in metres"
            )
        r = float(self.radius)
        if not np.isfinite(r) or r <= 0:
            raise TactbenchError(
                f"scene bound radius must be a positive number of metres, got {self.radius!r}; "
                "estimate the bound from spread-out touches"
            )
        c.setflags(write=False)
        object.__setattr__(self, "centre", c)
        object.__setattr__(self, "radius", r)

    def to_unit(self, x: ArrayLike) -> ArrayLike:
        """World metres (..., 3) -> unit-cube coordinates (..., 3); the cube maps to [-1, 1]^3.

        Works on numpy arrays and torch tensors (dtype and device of ``x`` are kept).
        """
        if isinstance(x, torch.Tensor):
            c = torch.tensor(self.centre.tolist(), dtype=x.dtype, device=x.device)
            return (x - c) / self.radius
        return (np.asarray(x) - self.centre) / self.radius

    def from_unit(self, u: ArrayLike) -> ArrayLike:
        """Unit-cube coordinates (..., 3) -> world metres (..., 3) (inverse of ``to_unit``)."""
        if isinstance(u, torch.Tensor):
            c = torch.tensor(self.centre.tolist(), dtype=u.dtype, device=u.device)
            return u * self.radius + c
        return np.asarray(u) * self.radius + self.centre

    def cube(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi): the (3,) corners of the bound cube in world metres."""
        return self.centre - self.radius, self.centre + self.radius

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: which points (N, 3) lie inside the bounding sphere (boundary included)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        return np.linalg.norm(p - self.centre, axis=1) <= self.radius * (1 + 1e-12)

    def to_dict(self) -> dict[str, object]:
        """JSON-friendly form: {"centre": [x, y, z], "radius": r}."""
        return {"centre": [float(v) for v in self.centre], "radius": self.radius}


def uniform_in_bound(bound: SceneBound, n: int, generator: torch.Generator) -> torch.Tensor:
    """(n, 3) float32 points uniform in the bound cube (world metres), seeded by ``generator``."""
    c = torch.tensor(bound.centre.tolist(), dtype=torch.float32)
    return c + (torch.rand(n, 3, generator=generator) * 2 - 1) * bound.radius


def bound_from_points(points: np.ndarray, margin: float = 1.5) -> SceneBound:
    """Bounding sphere of the touch (contact) points, enlarged by ``margin``.

    points: (N, 3) world metres, e.g. the contact points or the back-projected touch patches
    (never the ground truth). The centre is the centre of the points' axis-aligned bounding
    box (robust to uneven touch density, unlike the mean); the radius is ``margin`` times the
    largest distance from that centre to a point, so every point lies at most ``1/margin`` of
    the way out. With touches on one side only the object may extend past the bound: raise the
    margin then. A single point or coincident points give no size and are refused.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0:
        raise TactbenchError(
            f"bound_from_points needs an (N, 3) array of points, got shape {p.shape}; "
            "pass the touches' contact points in metres"
        )
    if not np.all(np.isfinite(p)):
        raise TactbenchError(
            "touch points contain NaN or infinite values; drop the broken touches first"
        )
    margin = float(margin)
    if not np.isfinite(margin) or margin < 1.0:
        raise TactbenchError(f"bound margin must be >= 1, got {margin}; use e.g. margin=1.5")
    centre = 0.5 * (p.min(axis=0) + p.max(axis=0))
    reach = float(np.linalg.norm(p - centre, axis=1).max())
    if reach <= 1e-9:
        raise TactbenchError(
            "all touch points coincide, so they give no scene size; "
            "use touches spread over the object"
        )
    return SceneBound(centre=centre, radius=margin * reach)
