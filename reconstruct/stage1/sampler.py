"""The tactile sampler of stage 1: the touches as torch tensors and seeded per-step batches.

Every touch is a virtual camera (docs/methods.md, TactileObservations). Its contact pixels give
rays that end on the observed surface (range ``t*``, outward normal ``n``); every pixel of the
footprint, touched or not, gives a ray through the sensor's own volume, which must be empty:
from ``free_depth`` behind the gel up to ``band_out`` before the observed surface (contact
pixels) or up to ``free_clearance`` before the undeformed gel plane (pixels without contact,
where the object may still lie just beyond the gel). World frame, metres, float32.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from reconstruct.observations import TactileObservations
from reconstruct.stage1.config import SamplerConfig
from tactbench.errors import TactbenchError


@dataclass(frozen=True, eq=False)
class TactileBatch:
    """One step's samples (world metres).

    surface (n,3) observed surface points and normal (n,3) their unit outward normals;
    ray_dir (n,3) the unit tactile ray directions through them (towards the object);
    offset_points (n,3) = surface + e normal with offsets e (n,) (``sdf = e`` there);
    band_points (n,3) = surface - s ray_dir with s (n,) (``s > 0``: in front of the surface);
    free_points (m,3) in the sensors' volume; origin (n,3) camera centres, t_obs (n,) ranges
    and t_near (n,) start of the free segment of the surface rays (for volume rendering).
    """

    surface: Tensor
    normal: Tensor
    ray_dir: Tensor
    offset_points: Tensor
    offset: Tensor
    band_points: Tensor
    band_offset: Tensor
    free_points: Tensor
    origin: Tensor
    t_obs: Tensor
    t_near: Tensor


@dataclass(frozen=True, eq=False)
class TactileData:
    """All touches as tensors: N contact pixels, K touches of P = H*W pixels.

    points, normals, dirs (N,3): contact points, unit outward normals, unit ray directions;
    t_obs (N,): range along the ray; touch, pixel (N,) long: touch and flat pixel index.
    centres (K,3), rot (K,3,3): world camera centres and rotations; pix_dirs (P,3) unit
    camera-frame pixel directions; free_lo (P,) and free_hi (K,P): free segment of every ray.
    """

    points: Tensor
    normals: Tensor
    dirs: Tensor
    t_obs: Tensor
    touch: Tensor
    pixel: Tensor
    centres: Tensor
    rot: Tensor
    pix_dirs: Tensor
    free_lo: Tensor
    free_hi: Tensor

    @classmethod
    def from_observations(cls, obs: TactileObservations, sampler: SamplerConfig) -> TactileData:
        """Build from observations with the sampler's bands (see the module docstring)."""
        band_out, free_depth = sampler.band_out, sampler.free_depth
        if len(obs.points) < 4:
            raise TactbenchError(
                f"stage 1 needs contact pixels, got {len(obs.points)}; use touches that "
                "press the object (contact masks are empty)"
            )
        cam = obs.camera
        origins, dirs, ranges = obs.rays()  # (K,3), (K,H,W,3), (K,H,W)
        k_idx, r_idx, c_idx = np.nonzero(obs.mask)
        pd = cam.pixel_rays()
        length = np.linalg.norm(pd, axis=-1).reshape(-1)  # |d| for z = 1: t = z_depth * length
        pix = (pd.reshape(-1, 3) / length[:, None]).astype(np.float32)
        t_obs = ranges[k_idx, r_idx, c_idx].astype(np.float32)
        flat = (ranges.reshape(len(obs), -1)).astype(np.float64)
        hi_free = np.where(
            flat > 0, flat - band_out, (cam.offset - sampler.free_clearance) * length[None]
        )
        lo = (cam.offset - free_depth) * length
        hi_free = np.maximum(hi_free, lo[None])
        wc = obs.world_T_camera()

        def f32(a: np.ndarray) -> Tensor:
            return torch.tensor(np.ascontiguousarray(a), dtype=torch.float32)

        return cls(
            points=f32(obs.points),
            normals=f32(obs.point_normals),
            dirs=f32(dirs[k_idx, r_idx, c_idx]),
            t_obs=f32(t_obs),
            touch=torch.tensor(k_idx, dtype=torch.long),
            pixel=torch.tensor(r_idx * cam.cols + c_idx, dtype=torch.long),
            centres=f32(origins),
            rot=f32(wc[:, :3, :3]),
            pix_dirs=f32(pix),
            free_lo=f32(lo),
            free_hi=f32(hi_free),
        )

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def sample(self, sampler: SamplerConfig, generator: torch.Generator) -> TactileBatch:
        """Seeded batch: ``sampler.rays`` contact pixels (with replacement) and
        ``sampler.free_points`` free-space points.

        Draw order from ``generator``: pixel indices, normal offsets, band offsets, free-space
        touch indices, pixels and depths. Offsets are uniform in ``[-band_in, band_out]``.
        """
        g, n_rays, n_free = generator, sampler.rays, sampler.free_points
        band_in, band_out = sampler.band_in, sampler.band_out
        idx = torch.randint(0, len(self), (n_rays,), generator=g)
        p, n, d = self.points[idx], self.normals[idx], self.dirs[idx]
        span = band_in + band_out
        e = torch.rand(n_rays, generator=g) * span - band_in
        s = torch.rand(n_rays, generator=g) * span - band_in
        k_free = torch.randint(0, self.centres.shape[0], (n_free,), generator=g)
        p_free = torch.randint(0, self.pix_dirs.shape[0], (n_free,), generator=g)
        u = torch.rand(n_free, generator=g)
        lo, hi = self.free_lo[p_free], self.free_hi[k_free, p_free]
        t = lo + u * (hi - lo)
        d_free = torch.einsum("nij,nj->ni", self.rot[k_free], self.pix_dirs[p_free])
        free = self.centres[k_free] + t[:, None] * d_free
        touch = self.touch[idx]
        return TactileBatch(
            surface=p,
            normal=n,
            ray_dir=d,
            offset_points=p + e[:, None] * n,
            offset=e,
            band_points=p - s[:, None] * d,
            band_offset=s,
            free_points=free,
            origin=self.centres[touch],
            t_obs=self.t_obs[idx],
            t_near=self.free_lo[self.pixel[idx]],
        )

