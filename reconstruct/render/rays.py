"""Rays and cameras for volume rendering (torch, float32, world metres).

Cameras follow OpenCV: camera x right, y down, z forward (viewing direction); ``cam_to_world``
is the 4x4 pose of the camera in the world. Pixel (row v, col u) is sampled at its centre
``(u + 0.5, v + 0.5)``, as the tactile virtual camera of ARCHITECTURE.md does.

Orbit cameras (views for guidance) look at the scene-bound centre from ``d * radius`` with
``d`` in [2.5, 3.0] (REFERENCE's unit-scene range scaled by the bound radius), elevation in
[-80, 80] deg above the world x-z plane (up = world +y), azimuth uniform in [-180, 180) deg.
Default field of view: the vertical (= horizontal, square images) FoV at which the bound
sphere exactly fills the image from the nearest distance, ``2 asin(1 / d_min)`` = 47.2 deg for
``d_min = 2.5``; from ``d = 3`` it fills 83 % of the width. The touch-estimated bound has a
margin of 1.5, so the object itself spans about 1/1.5 of that.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Protocol

import numpy as np
import torch
from torch import Tensor

from tactbench.errors import TactbenchError


class BoundLike(Protocol):
    """Anything with a sphere ``centre`` ((3,) metres) and ``radius`` (metres): a SceneBound."""

    centre: Any
    radius: float


@dataclass(frozen=True, eq=False)
class Rays:
    """N rays in the world frame (metres).

    origins (N,3); directions (N,3) unit; near, far (N,) distances along the direction
    (``far <= near`` marks an empty interval, e.g. a ray that misses the bound);
    z_scale (N,) or None: ``dot(direction, camera +z)`` for rays from a pinhole camera, so that
    the camera z-depth of a point at distance t is ``t * z_scale``.
    """

    origins: Tensor
    directions: Tensor
    near: Tensor
    far: Tensor
    z_scale: Tensor | None = None

    def __len__(self) -> int:
        return int(self.origins.shape[0])

    def at(self, t: Tensor) -> Tensor:
        """Points at distances t: (N,) -> (N,3) or (N,S) -> (N,S,3)."""
        if t.dim() == 1:
            return self.origins + t[:, None] * self.directions
        return self.origins[:, None, :] + t[..., None] * self.directions[:, None, :]

    def index(self, idx: Tensor) -> Rays:
        """The rays selected by an index or boolean mask (N,)."""
        z = None if self.z_scale is None else self.z_scale[idx]
        return Rays(self.origins[idx], self.directions[idx], self.near[idx], self.far[idx], z)

    @staticmethod
    def cat(rays: list[Rays]) -> Rays:
        """Concatenate ray batches (z_scale kept only if every batch has it)."""
        zs = [r.z_scale for r in rays]
        z = None if any(v is None for v in zs) else torch.cat(zs)  # type: ignore[arg-type]
        return Rays(
            torch.cat([r.origins for r in rays]),
            torch.cat([r.directions for r in rays]),
            torch.cat([r.near for r in rays]),
            torch.cat([r.far for r in rays]),
            z,
        )


def as_f32(x: Any, name: str, shape: tuple[int, ...]) -> Tensor:
    """x (array or tensor) as a float32 tensor whose trailing dimensions are ``shape``."""
    if isinstance(x, Tensor):
        t = x.to(torch.float32)
    else:
        t = torch.tensor(np.array(x, dtype=np.float64), dtype=torch.float32)
    if t.shape[-len(shape):] != shape:
        raise TactbenchError(
            f"{name} must have shape (..., {', '.join(map(str, shape))}), got {tuple(t.shape)}; "
            "pass a matrix in the documented layout"
        )
    return t


def pinhole_rays(
    intrinsics: Any,
    cam_to_world: Any,
    rows: int,
    cols: int,
    pixels: Any | None = None,
    near: float = 0.0,
    far: float = math.inf,
) -> Rays:
    """Rays through pixel centres of an OpenCV pinhole camera.

    intrinsics (3,3) or (B,3,3); cam_to_world (4,4) or (B,4,4); pixels None (every pixel,
    row-major) or (M,2) int (row, col), or (B,M,2) per camera. Returns B*M rays
    (camera-major) starting at the camera centres, with unit directions, the given near/far and
    z_scale set.
    """
    k = as_f32(intrinsics, "intrinsics", (3, 3))
    pose = as_f32(cam_to_world, "cam_to_world", (4, 4))
    if pose.dim() == 2:
        pose = pose[None]
    b = pose.shape[0]
    k = k.expand(b, 3, 3) if k.dim() == 2 else k
    if k.shape[0] != b:
        raise TactbenchError(
            f"got {k.shape[0]} intrinsics for {b} cameras; pass one (3,3) or one per camera"
        )
    if pixels is None:
        vv, uu = torch.meshgrid(torch.arange(rows), torch.arange(cols), indexing="ij")
        pix = torch.stack([vv.reshape(-1), uu.reshape(-1)], dim=-1)
    else:
        pix = pixels if isinstance(pixels, Tensor) else torch.tensor(np.array(pixels))
        if pix.shape[-1] != 2 or pix.dim() not in (2, 3):
            raise TactbenchError(
                f"pixels must be (M, 2) or (B, M, 2) (row, col), got {tuple(pix.shape)}"
            )
        if pix.numel() and (
            pix[..., 0].min() < 0 or pix[..., 0].max() >= rows
            or pix[..., 1].min() < 0 or pix[..., 1].max() >= cols
        ):
            raise TactbenchError(f"pixel indices fall outside the {rows}x{cols} image")
    pix = pix.to(torch.float32)
    pix = pix.expand(b, *pix.shape[-2:]) if pix.dim() == 2 else pix
    if pix.shape[0] != b:
        raise TactbenchError(f"got pixels for {pix.shape[0]} cameras, expected {b}")
    u = pix[..., 1] + 0.5
    v = pix[..., 0] + 0.5
    fx, fy = k[:, 0, 0, None], k[:, 1, 1, None]
    cx, cy, skew = k[:, 0, 2, None], k[:, 1, 2, None], k[:, 0, 1, None]
    y = (v - cy) / fy
    x = (u - cx - skew * y) / fx
    d_cam = torch.stack([x, y, torch.ones_like(x)], dim=-1)  # (B,M,3), z = 1
    inv_norm = torch.rsqrt((d_cam * d_cam).sum(-1))
    d_world = torch.einsum("bij,bmj->bmi", pose[:, :3, :3], d_cam) * inv_norm[..., None]
    origins = pose[:, None, :3, 3].expand_as(d_world)
    n = d_world.shape[0] * d_world.shape[1]
    return Rays(
        origins.reshape(n, 3).contiguous(),
        d_world.reshape(n, 3),
        torch.full((n,), float(near)),
        torch.full((n,), float(far)),
        inv_norm.reshape(n),
    )


def ray_sphere_interval(rays: Rays, centre: Any, radius: float) -> Rays:
    """The rays clipped to a sphere: near/far = the entry/exit distances (near >= 0).

    Rays that miss the sphere (or whose sphere lies behind the origin) get
    ``near = far`` (an empty interval). z_scale is kept.
    """
    c = torch.tensor(np.array(centre, dtype=np.float64), dtype=torch.float32)
    oc = rays.origins - c
    b = (oc * rays.directions).sum(-1)  # t of the closest approach is -b
    disc = b * b - ((oc * oc).sum(-1) - float(radius) ** 2)
    root = torch.sqrt(disc.clamp(min=0.0))
    near = (-b - root).clamp(min=0.0)
    far = -b + root
    miss = (disc < 0) | (far <= 0)
    t_close = (-b).clamp(min=0.0)
    near = torch.where(miss, t_close, near)
    far = torch.where(miss, t_close, far)
    return replace(rays, near=near, far=far)


def fov_intrinsics(fov_deg: float, size: int) -> Tensor:
    """(3,3) float32 intrinsics of a square ``size``x``size`` camera with the given FoV (deg)."""
    if not 0.0 < fov_deg < 180.0:
        raise TactbenchError(f"field of view must be in (0, 180) degrees, got {fov_deg}")
    f = 0.5 * size / math.tan(math.radians(fov_deg) / 2.0)
    return torch.tensor([[f, 0.0, size / 2.0], [0.0, f, size / 2.0], [0.0, 0.0, 1.0]])


def look_at(
    eye: Tensor, target: Tensor, up: tuple[float, float, float] = (0.0, 1.0, 0.0)
) -> Tensor:
    """(B,4,4) OpenCV cam_to_world for cameras at eye (B,3) looking at target (3,) or (B,3).

    Camera z = forward, x = forward x up (right), y = forward x x (down in the image).
    Forward must not be parallel to ``up``.
    """
    fwd = torch.nn.functional.normalize(target - eye, dim=-1)
    upv = torch.tensor(up, dtype=eye.dtype).expand_as(fwd)
    right = torch.linalg.cross(fwd, upv, dim=-1)
    if bool((right.norm(dim=-1) < 1e-6).any()):
        raise TactbenchError("a camera looks straight along the up axis; keep |elevation| < 90")
    right = torch.nn.functional.normalize(right, dim=-1)
    down = torch.linalg.cross(fwd, right, dim=-1)
    pose = torch.eye(4, dtype=eye.dtype).repeat(eye.shape[0], 1, 1)
    pose[:, :3, 0], pose[:, :3, 1], pose[:, :3, 2], pose[:, :3, 3] = right, down, fwd, eye
    return pose


def orbit_poses(
    centre: Any, distance: Tensor, elevation_deg: Tensor, azimuth_deg: Tensor
) -> Tensor:
    """(B,4,4) OpenCV cam_to_world at the given distances (metres) and angles (deg, (B,)).

    Position = centre + distance * (cos(el) sin(az), sin(el), cos(el) cos(az)); azimuth 0
    looks from world +z, elevation 90 from world +y.
    """
    c = torch.tensor(np.array(centre, dtype=np.float64), dtype=torch.float32)
    el, az = torch.deg2rad(elevation_deg.float()), torch.deg2rad(azimuth_deg.float())
    offset = torch.stack(
        [torch.cos(el) * torch.sin(az), torch.sin(el), torch.cos(el) * torch.cos(az)], dim=-1
    )
    return look_at(c + distance.float()[:, None] * offset, c)


def object_fov(margin: float, distance: float = 2.5) -> float:
    """Field of view (deg) in which a sphere of radius ``bound.radius / margin`` (the object the
    touches spread over, when the bound is ``margin`` x their reach) fills the image from
    ``distance`` bound radii: ``2 asin(1 / (distance * margin))``."""
    if not distance * margin > 1.0:
        raise TactbenchError(f"distance x margin must exceed 1, got {distance} x {margin}")
    return math.degrees(2.0 * math.asin(1.0 / (distance * margin)))


def pixel_footprint(fov_deg: float, size: int, distance: float = 2.5) -> float:
    """Side of one pixel of a ``size``-pixel image with field of view ``fov_deg`` on a plane
    ``distance`` away (in the unit of ``distance``, e.g. bound radii)."""
    return 2.0 * distance * math.tan(math.radians(fov_deg) / 2.0) / size


def orbit_cameras(
    bound: BoundLike,
    n: int,
    generator: torch.Generator,
    distance: tuple[float, float] = (2.5, 3.0),
    elevation: tuple[float, float] = (-80.0, 80.0),
    fov_deg: float | None = None,
    size: int = 64,
) -> tuple[Tensor, Tensor]:
    """n random views around a bound: (cam_to_world (n,4,4) OpenCV, intrinsics (3,3) for size).

    distance: range of multiples of ``bound.radius``; elevation: degree range (uniform);
    azimuth uniform in [-180, 180). fov_deg None: ``2 asin(1 / distance[0])`` (the bound sphere
    fills the image from the nearest distance; module docstring). Same generator state ->
    identical cameras.
    """
    lo_d, hi_d = float(distance[0]), float(distance[1])
    if not 1.0 < lo_d <= hi_d:
        raise TactbenchError(
            f"orbit distance range must satisfy 1 < min <= max (in bound radii), got {distance}"
        )
    if not -90.0 < elevation[0] <= elevation[1] < 90.0:
        raise TactbenchError(f"elevation range must lie inside (-90, 90) degrees, got {elevation}")
    if n < 1:
        raise TactbenchError(f"need at least one orbit camera, got n={n}")
    u = torch.rand(n, 3, generator=generator)
    d = (lo_d + (hi_d - lo_d) * u[:, 0]) * float(bound.radius)
    el = elevation[0] + (elevation[1] - elevation[0]) * u[:, 1]
    az = -180.0 + 360.0 * u[:, 2]
    fov = math.degrees(2.0 * math.asin(1.0 / lo_d)) if fov_deg is None else float(fov_deg)
    return orbit_poses(bound.centre, d, el, az), fov_intrinsics(fov, size)
