"""Stage 2's guided views: orbit cameras of the current mesh, rasterised as normal maps in the
stage-1 encoding (:func:`reconstruct.render.encode_normal_map`) for the guidance, with the
nearness map as a fourth channel for a prior that has one. A pixel is surface where its ray hits
the mesh (opacity 1, no antialiasing), else background."""

from __future__ import annotations

import torch
from torch import Tensor

from reconstruct.geometry import SceneBound
from reconstruct.render import (
    camera_normals,
    encode_views,
    object_fov,
    orbit_cameras,
    pinhole_rays,
    rasterise,
)


def mesh_normal_maps(verts: Tensor, faces: Tensor, bound: SceneBound, margin: float,
                     count: int, size: int, generator: torch.Generator,
                     nearness: bool = False) -> Tensor:
    """(count, 3, size, size) normal maps in [0, 1] of the mesh ``verts`` (V, 3) metres /
    ``faces`` from ``count`` orbit cameras drawn from ``generator`` (as stage 1 draws them;
    ``margin``: the bound's margin around the contact points, which sets the field of view);
    ``nearness``: a fourth channel, the nearness map (:func:`encode_nearness`): (count, 4,
    size, size)."""
    cams, k = orbit_cameras(bound, count, generator, size=size, fov_deg=object_fov(margin))
    rays = pinhole_rays(k, cams, size, size)
    hits = rasterise(verts, faces, rays.origins.double(), rays.directions.double())
    normal = hits.normal.reshape(count, size * size, 3)
    n_cam = camera_normals(cams[:, :3, :3].double(), normal)
    opacity = hits.hit.reshape(count, size, size).to(n_cam.dtype)
    depth = hits.t.reshape(count, size, size) * opacity
    return encode_views(n_cam.reshape(count, size, size, 3), opacity, depth, cams, bound,
                        nearness=nearness).float()
