"""GridSDF: an SDF sampled on a regular grid over the bound cube, read back by trilinear
interpolation (world metres): a cheap, frozen stand-in of a field for sphere tracing."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
import torch.nn.functional as F  # noqa: N812 - the usual alias
from torch import Tensor

from reconstruct.geometry.bound import SceneBound
from reconstruct.geometry.extract import sample_grid_near


@dataclass(frozen=True, eq=False)
class GridSDF:
    """SDF values on the vertices of a regular grid over a bound's cube.

    volume: (1, 1, R, R, R) float32 in ``grid_sample``'s (z, y, x) order, vertex (i, j, k) at
    ``centre - radius + (i, j, k) * 2 radius / (R - 1)``; centre (3,) metres; radius metres.
    Points outside the cube read the nearest border value.
    """

    volume: Tensor
    centre: Tensor
    radius: float

    @classmethod
    def sample(cls, sdf_fn: Callable[[Tensor], Tensor], bound: SceneBound, resolution: int
               ) -> GridSDF:
        """Sample ``sdf_fn`` (world metres -> metres) on a ``resolution``^3 vertex grid
        (exactly near the surface, :func:`~reconstruct.geometry.sample_grid_near`)."""
        values = torch.from_numpy(sample_grid_near(sdf_fn, bound, resolution))
        centre = torch.tensor(bound.centre, dtype=torch.float32)
        return cls(values.permute(2, 1, 0)[None, None].contiguous(), centre, float(bound.radius))

    def sdf(self, x: Tensor) -> Tensor:
        """(N, 3) world metres -> (N,) interpolated signed distance, metres (no gradient)."""
        u = ((x.float() - self.centre) / self.radius).reshape(1, -1, 1, 1, 3)
        out = F.grid_sample(self.volume, u, mode="bilinear", padding_mode="border",
                            align_corners=True)
        return out.reshape(-1)
