"""The tactile sampler of stage 1: the touches as torch tensors and seeded per-step batches.

Every touch is a virtual camera (docs/methods.md, TactileObservations). Its contact pixels give
rays that end on the observed surface (range ``t*``, outward normal ``n``); every pixel of the
footprint, touched or not, gives a ray through the sensor's own volume, which must be empty:
from ``free_depth`` behind the gel up to ``band_out`` before the observed surface (contact
pixels) or up to ``free_clearance`` before the undeformed gel plane (pixels without contact,
where the object may still lie just beyond the gel). Touches that say where their straight
approach began (``approach_start``: active touch) add the tube the sensor swept on the way, as
wide as the sensor's shorter side, which was free too (:func:`approach_tubes`). World frame,
metres, float32.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from reconstruct.observations import TactileObservations
from reconstruct.stage1.config import SamplerConfig
from tactbench.dataset import APPROACH_CLEARANCE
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
    camera-frame pixel directions; free_lo (P,) and free_hi (K,P): free segment of every ray;
    tube_start, tube_end (T,3) and tube_radius: the approach tubes' near and far ends and
    radius (None: the touches carry no approach starts).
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
    tube_start: Tensor | None = None
    tube_end: Tensor | None = None
    tube_radius: float = 0.0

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

        tubes = approach_tubes(obs)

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
            tube_start=None if tubes is None else f32(tubes[0]),
            tube_end=None if tubes is None else f32(tubes[1]),
            tube_radius=0.0 if tubes is None else tubes[2],
        )

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def sample(self, sampler: SamplerConfig, generator: torch.Generator) -> TactileBatch:
        """Seeded batch: ``sampler.rays`` contact pixels (with replacement) and
        ``sampler.free_points`` free-space points (plus ``sampler.path_points`` in the
        approach tubes, when there are any).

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
        if self.tube_start is not None and sampler.path_points:  # drawn last: old draws stay
            free = torch.cat([free, self._tube_points(sampler.path_points, g)])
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

    def _tube_points(self, n: int, g: torch.Generator) -> Tensor:
        """``n`` points uniform along the approach tubes, uniform over their discs."""
        k = torch.randint(0, self.tube_start.shape[0], (n,), generator=g)
        u = torch.rand(n, generator=g)
        radius = self.tube_radius * torch.sqrt(torch.rand(n, generator=g))
        angle = 2 * torch.pi * torch.rand(n, generator=g)
        a, b = self.tube_start[k], self.tube_end[k]
        axis = (b - a) / torch.linalg.norm(b - a, dim=1, keepdim=True)
        helper = torch.where(axis[:, :1].abs() < 0.9, torch.tensor([[1.0, 0.0, 0.0]]),
                             torch.tensor([[0.0, 1.0, 0.0]]))
        side = torch.linalg.cross(axis, helper)
        side = side / torch.linalg.norm(side, dim=1, keepdim=True)
        up = torch.linalg.cross(axis, side)
        lateral = (torch.cos(angle) * radius)[:, None] * side \
            + (torch.sin(angle) * radius)[:, None] * up
        return a + u[:, None] * (b - a) + lateral


def approach_tubes(obs: TactileObservations, reach: float = 1.5
                   ) -> tuple[np.ndarray, np.ndarray, float] | None:
    """The free tubes of the touches' approaches: their near ends (T,3) and far ends (T,3),
    world metres, and the radius (half the sensor's shorter side); None when the touches carry
    no approach starts.

    Each runs from the touch's ``approach_start`` to ``APPROACH_CLEARANCE`` before its contact
    point, cut to ``reach`` times the contact points' bounding sphere (where the field is);
    tubes shorter than a millimetre are left out.
    """
    if obs.approach_start is None or len(obs.points) == 0:
        return None
    centre, radius = obs.bounding_sphere()
    start, contact = np.asarray(obs.approach_start), np.asarray(obs.contact_point)
    length = np.linalg.norm(start - contact, axis=1)
    axis = (start - contact) / np.maximum(length, 1e-12)[:, None]
    end = contact + APPROACH_CLEARANCE * axis
    rel = end - centre  # leave the sphere of reach * radius: |rel + s axis| = reach * radius
    b = np.sum(rel * axis, axis=1)
    exit_s = -b + np.sqrt(np.maximum(b * b - np.sum(rel * rel, axis=1)
                                     + (reach * radius) ** 2, 0.0))
    span = np.minimum(length - APPROACH_CLEARANCE, exit_s)
    keep = span > 1e-3
    if not keep.any():
        return None
    cam = obs.camera
    tube_radius = 0.5 * min(cam.rows, cam.cols) * cam.pixel_size
    return end[keep], (end + span[:, None] * axis)[keep], float(tube_radius)
