"""The touches as the rays stage 2 renders: every sensor pixel of every touch's virtual
camera, with the observed range and normal where the gel made contact, and the free range
(up to ``clearance`` before the undeformed gel plane) where it did not. A ray starts ``start``
metres behind the gel, not at the camera: what lies nearer is inside the sensor's body, so a
surface there (a wrong part of the current mesh) must not hide the touched one. World
metres, float64; ranges are measured from the ray's start.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from reconstruct.observations import TactileObservations


@dataclass(frozen=True, eq=False)
class RayBatch:
    """Sampled rays: origins, unit directions (N, 3); contact rays also carry the observed
    range t_obs (N,), normal (N, 3) and point (N, 3); free rays the limit t_free (N,)."""

    origins: Tensor
    directions: Tensor
    t_obs: Tensor | None = None
    normal: Tensor | None = None
    point: Tensor | None = None
    t_free: Tensor | None = None


@dataclass(frozen=True, eq=False)
class TouchRays:
    """origin (K, 3) camera centres; directions (K, P, 3) unit world rays of the P pixels;
    t_start (P,) where each pixel's ray starts; contact (C,) flat indices ``k P + p`` of
    contact pixels with t_obs (C,) (from the start), normal (C, 3); empty (E,) flat indices of
    pixels without contact; t_free (P,) their free range (from the start)."""

    origin: Tensor
    directions: Tensor
    t_start: Tensor
    contact: Tensor
    t_obs: Tensor
    normal: Tensor
    empty: Tensor
    t_free: Tensor

    @classmethod
    def from_observations(cls, obs: TactileObservations, clearance: float, start: float
                          ) -> TouchRays:
        """The rays of every touch of ``obs``; ``clearance``, ``start``: metres (module
        docstring)."""
        origin, dirs, ranges = obs.rays()
        k = len(obs)
        flat_mask = obs.mask.reshape(-1)
        length = np.linalg.norm(obs.camera.pixel_rays(), axis=-1).reshape(-1)
        t_start = max(obs.camera.offset - start, 0.0) * length
        t_obs = ranges.reshape(k, -1) - t_start[None]
        f64 = lambda a: torch.as_tensor(np.ascontiguousarray(a), dtype=torch.float64)  # noqa: E731
        return cls(
            origin=f64(origin),
            directions=f64(dirs.reshape(k, -1, 3)),
            t_start=f64(t_start),
            contact=torch.from_numpy(np.flatnonzero(flat_mask)),
            t_obs=f64(t_obs.reshape(-1)[flat_mask]),
            normal=f64(obs.normal.reshape(-1, 3)[flat_mask]),
            empty=torch.from_numpy(np.flatnonzero(~flat_mask)),
            t_free=f64(max(obs.camera.offset - clearance, 0.0) * length - t_start),
        )

    def _rays(self, flat: Tensor) -> tuple[Tensor, Tensor]:
        p = self.directions.shape[1]
        d = self.directions.reshape(-1, 3)[flat]
        return self.origin[flat // p] + self.t_start[flat % p, None] * d, d

    def sample(self, n_contact: int, n_free: int, touches: int, generator: torch.Generator
               ) -> tuple[RayBatch, RayBatch]:
        """(contact, free) rays of at most ``touches`` touches drawn for this step, then
        ``n_contact`` / ``n_free`` pixels of those with replacement. Draw order from
        ``generator``: the touches, the contact pixels, the free pixels."""
        k, p = self.directions.shape[:2]
        chosen = torch.zeros(k, dtype=torch.bool)
        chosen[torch.randperm(k, generator=generator)[:touches]] = True
        pool = torch.nonzero(chosen[self.contact // p])[:, 0]
        pick = pool[torch.randint(0, len(pool), (n_contact,), generator=generator)] \
            if len(pool) else pool
        o, d = self._rays(self.contact[pick])
        t = self.t_obs[pick]
        contact = RayBatch(o, d, t, self.normal[pick], o + t[:, None] * d)
        empty = self.empty[chosen[self.empty // p]]
        flat = empty[torch.randint(0, len(empty), (n_free,), generator=generator)] \
            if len(empty) else empty
        o, d = self._rays(flat)
        return contact, RayBatch(o, d, t_free=self.t_free[flat % p])
