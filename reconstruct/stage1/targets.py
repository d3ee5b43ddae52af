"""Denoised targets for stage 1's guided steps (``guidance.targets``, off by default).

Instead of SDS's one-step gradient, every ``refresh`` guided steps a set of orbit views of the
field is rendered and denoised by the backend from a high timestep (SDEdit,
``backend.edit``). The guided steps between refreshes pull renders of those views towards the
targets, and, with a prior that sees depth and ``carve`` > 0, penalise the field inside
wherever a target's surface lies behind the render's: the free-space term of the touches,
applied to what the prior says is hollow (:func:`carve_segments`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import torch
from scipy.spatial import cKDTree
from torch import Tensor

from reconstruct.geometry import SceneBound, SDFField
from reconstruct.losses import free_space_loss
from reconstruct.render import fov_intrinsics, object_fov, pinhole_rays
from reconstruct.stage1.near_touches import touch_weight


class Segments(NamedTuple):
    """Ray segments to carve: origins and unit directions (N, 3), start and end (N,) metres."""

    origins: Tensor
    directions: Tensor
    lo: Tensor
    hi: Tensor


class Targets(NamedTuple):
    """One refresh: cameras (V, 4, 4), target images (V, C, S, S), carve segments."""

    cams: Tensor
    images: Tensor
    segments: Segments | None


def ray_distance(nearness: Tensor, cams: Tensor, bound: SceneBound) -> Tensor:
    """(V, S, S) ray distance that a nearness map (V, S, S) encodes (``encode_nearness``
    inverted for an opaque pixel: ``t = D + R - 2 R q``)."""
    centre = torch.as_tensor(np.array(bound.centre, dtype=np.float64), dtype=nearness.dtype)
    d = torch.linalg.vector_norm(cams[:, :3, 3].to(nearness.dtype) - centre, dim=-1)
    r = float(bound.radius)
    return d.reshape(-1, 1, 1) + r - 2.0 * r * nearness


def carve_segments(render: Tensor, target: Tensor, cams: Tensor, bound: SceneBound,
                   margin_fov: float, margin: float, opaque: float = 0.05) -> Segments:
    """The ray segments from ``margin`` behind the render's surface to ``margin`` before the
    target's, for pixels where both are surface (nearness above ``opaque``) and the target is
    deeper by more than ``2 margin``. render / target (V, 4, S, S) with nearness last."""
    s = render.shape[-1]
    k = fov_intrinsics(object_fov(margin_fov), s)
    rays = pinhole_rays(k, cams, s, s)
    q_r, q_t = render[:, 3], target[:, 3]
    lo = ray_distance(q_r, cams, bound).reshape(-1) + margin
    hi = ray_distance(q_t, cams, bound).reshape(-1) - margin
    keep = ((q_r > opaque) & (q_t > opaque)).reshape(-1) & (hi > lo)
    return Segments(rays.origins[keep], rays.directions[keep], lo[keep], hi[keep])


def carve_loss(field: SDFField, seg: Segments, count: int, touches: cKDTree | None,
               near_far: tuple[float, float], generator: torch.Generator) -> Tensor:
    """The free-space penalty of ``count`` points drawn on ``seg`` (uniform segment, then
    uniform along it), weighted down near the touches (``near_far``, as the touch mask)."""
    if len(seg.lo) == 0:
        return torch.zeros(())
    i = torch.randint(0, len(seg.lo), (count,), generator=generator)
    u = torch.rand(count, generator=generator)
    t = seg.lo[i] + u * (seg.hi[i] - seg.lo[i])
    x = seg.origins[i] + t[:, None] * seg.directions[i]
    sdf = field.sdf(x) / field.radius
    if touches is not None and near_far[1] > 0:
        w = torch.as_tensor(touch_weight(touches, x.double().numpy(), *near_far), dtype=sdf.dtype)
        sdf = sdf * w
    return free_space_loss(sdf, 0.0, "l1")


def refresh_targets(cams: Tensor, render: Callable[[Tensor], Tensor],
                    edit: Callable[[Tensor], Tensor], bound: SceneBound, margin_fov: float,
                    carve_margin: float | None, draws: int = 1) -> Targets:
    """Render ``cams`` without gradients, denoise them ``draws`` times with ``edit`` (one
    batch) and (``carve_margin`` not None) find the segments to carve: where every draw's
    surface lies behind the render's (the nearest draw's nearness)."""
    with torch.no_grad():
        images = render(cams)
    edited = edit(images.repeat(draws, 1, 1, 1)).reshape(draws, *images.shape)
    seg = None
    if carve_margin is not None and images.shape[1] == 4:
        nearest = edited[0].clone()
        nearest[:, 3] = edited[:, :, 3].amax(0)
        nearest[:, 3][(edited[:, :, 3] <= 0.05).any(0)] = 0.0  # a draw saw background
        seg = carve_segments(images, nearest, cams, bound, margin_fov, carve_margin)
    return Targets(cams, edited[0], seg)
