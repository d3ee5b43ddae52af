"""Whole-image renders from pinhole cameras: normal maps for guidance, depth maps for touches.

A guided view may carry a fourth channel, the nearness of :func:`encode_nearness`.

Normal-map encoding (the issue-4 contract; the prior of issue 5 is trained on it): world
normals are rotated into the camera (``R^T n``, OpenCV axes x right, y down, z forward), then
y and z are flipped to the OpenGL convention (x right, y up, z towards the viewer), mapped
``rgb = (n + 1) / 2`` and composited over white by the rendered opacity,
``img = opacity * rgb + (1 - opacity)``. A surface facing the camera is (0.5, 0.5, 1.0).
With ``NeuSConfig.normalize_normals`` (default) ``n`` is the unit composited normal; without
it ``n = sum w_i n_i / opacity``, i.e. the per-sample colours composited as they are.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
import torch.nn.functional as F  # noqa: N812 - the usual alias
from torch import Tensor

from reconstruct.render.neus import NeuSConfig, SDFLike, render_rays
from reconstruct.render.rays import BoundLike, as_f32, pinhole_rays, ray_sphere_interval
from tactbench.errors import TactbenchError

_GL = torch.tensor([1.0, -1.0, -1.0])  # OpenCV camera axes -> OpenGL camera axes


def camera_normals(rotation: Tensor, normal: Tensor) -> Tensor:
    """World normals (B, M, 3) in the OpenGL axes of cameras with world rotations ``rotation``
    (B, 3, 3) (OpenCV camera-to-world): ``R^T n``, then y and z flipped."""
    # (R^T n)_i = sum_j R_ji n_j
    return torch.einsum("bji,bmj->bmi", rotation, normal) * _GL.to(normal.dtype)


def render_pinhole(
    field: SDFLike,
    cam_to_world: Any,
    intrinsics: Any,
    rows: int,
    cols: int,
    inv_s: Tensor | float,
    config: NeuSConfig,
    bound: BoundLike,
    generator: torch.Generator | None = None,
    tracer: SDFLike | None = None,
) -> dict[str, Tensor]:
    """Render every pixel of B cameras, rays clipped to the bound sphere.

    cam_to_world (B,4,4) or (4,4) OpenCV; intrinsics (3,3) or (B,3,3); tracer: what the
    sphere tracing reads instead of ``field`` (``render_rays``).
    Returns depth (B,H,W) t along the ray (0 where empty), z_depth (B,H,W) camera z-depth,
    opacity (B,H,W), normal (B,H,W,3) world (weight-composited), normal_cam (B,H,W,3) the
    same in OpenGL camera axes, and ``rays`` (the render_rays output, for extra losses).
    """
    pose = as_f32(cam_to_world, "cam_to_world", (4, 4))
    pose = pose[None] if pose.dim() == 2 else pose
    b = pose.shape[0]
    rays = pinhole_rays(intrinsics, pose, rows, cols)
    rays = ray_sphere_interval(rays, bound.centre, float(bound.radius))
    out = render_rays(field, rays, inv_s, config, float(bound.radius), generator=generator,
                      tracer=tracer)
    normal = out["normal"].reshape(b, rows * cols, 3)
    n_cam = camera_normals(pose[:, :3, :3], normal)
    return {
        "depth": out["depth"].reshape(b, rows, cols),
        "z_depth": out["z_depth"].reshape(b, rows, cols),
        "opacity": out["opacity"].reshape(b, rows, cols),
        "normal": normal.reshape(b, rows, cols, 3),
        "normal_cam": n_cam.reshape(b, rows, cols, 3),
        "rays": out,  # type: ignore[dict-item]
    }


def encode_normal_map(normal_cam: Tensor, opacity: Tensor, normalize: bool = True) -> Tensor:
    """(B,H,W,3) weight-composited OpenGL camera normals + (B,H,W) opacity -> (B,3,H,W) in [0,1].

    See the module docstring for the encoding.
    """
    a = opacity[..., None]
    if normalize:
        rgb = 0.5 * (F.normalize(normal_cam, dim=-1, eps=1e-12) + 1.0)
        img = a * rgb + (1.0 - a)
    else:
        img = 0.5 * normal_cam + 1.0 - 0.5 * a
    return img.clamp(0.0, 1.0).permute(0, 3, 1, 2).contiguous()


def encode_nearness(depth: Tensor, opacity: Tensor, cam_to_world: Tensor, centre: Any,
                    radius: Any) -> Tensor:
    """(B,H,W) weight-composited ray distance ``sum w t`` and opacity -> (B,1,H,W) nearness in
    [0, 1]: ``(D + R - t) / 2R`` composited over 0, where D is each camera's distance to the
    bound centre and R the bound radius (metres; cam_to_world (B,4,4), centre (3,) or (B,3),
    radius scalar or (B,)). The front of the bound sphere is 1, its centre 0.5, its back and
    the background 0; unlike a normal map it tells a lid from a hollow below it.
    """
    centre = torch.as_tensor(np.array(centre, dtype=np.float64), dtype=depth.dtype)  # a copy
    d = torch.linalg.vector_norm(cam_to_world[:, :3, 3].to(depth.dtype) - centre, dim=-1)
    r = torch.as_tensor(radius, dtype=depth.dtype).reshape(-1, 1, 1)
    q = (opacity * (d.reshape(-1, 1, 1) + r) - depth) / (2.0 * r)
    return q.clamp(0.0, 1.0)[:, None]


def encode_views(normal_cam: Tensor, opacity: Tensor, depth: Tensor, cam_to_world: Tensor,
                 bound: BoundLike, normalize: bool = True, nearness: bool = False) -> Tensor:
    """What guidance sees of a render: the (B,3,H,W) normal map of :func:`encode_normal_map`,
    with ``nearness`` also :func:`encode_nearness` as a fourth channel (B,4,H,W).

    normal_cam (B,H,W,3), opacity and depth (``sum w t``) (B,H,W), cam_to_world (B,4,4),
    bound: ``.centre`` and ``.radius``.
    """
    images = encode_normal_map(normal_cam, opacity, normalize)
    if not nearness:
        return images
    near = encode_nearness(depth, opacity, cam_to_world, bound.centre, bound.radius)
    return torch.cat([images, near.to(images.dtype)], 1)


def render_normal_maps(
    field: SDFLike,
    cam_to_world: Any,
    intrinsics: Any,
    size: int,
    inv_s: Tensor | float,
    config: NeuSConfig,
    bound: BoundLike,
    generator: torch.Generator | None = None,
    nearness: bool = False,
) -> Tensor:
    """(B,3,size,size) float32 normal maps in [0,1] (contract encoding), differentiable.

    cam_to_world (B,4,4) OpenCV (e.g. from ``orbit_cameras``); intrinsics (3,3) for ``size``;
    bound: the scene bound (``.centre``, ``.radius``) clipping the rays; nearness: a fourth
    channel, :func:`encode_nearness` (for a prior that has one).
    """
    if size < 1:
        raise TactbenchError(f"normal-map size must be a positive number of pixels, got {size}")
    r = render_pinhole(field, cam_to_world, intrinsics, size, size, inv_s, config, bound,
                       generator)
    pose = as_f32(cam_to_world, "cam_to_world", (4, 4)).reshape(-1, 4, 4)
    return encode_views(r["normal_cam"], r["opacity"], r["depth"], pose, bound,
                        config.normalize_normals, nearness)


def render_depth_map(
    field: SDFLike,
    cam_to_world: Any,
    intrinsics: Any,
    rows: int,
    cols: int,
    inv_s: Tensor | float,
    config: NeuSConfig,
    bound: BoundLike,
    generator: torch.Generator | None = None,
) -> Tensor:
    """(B,rows,cols) camera z-depth in metres (``t * dot(dir, camera z)``), 0 where empty.

    For the tactile virtual cameras: cam_to_world = world_T_sensor @ sensor_T_camera.
    Partly opaque pixels blend towards 0 (the depth is weight-composited over 0, like the
    dataset's "0 where there is no contact").
    """
    r = render_pinhole(field, cam_to_world, intrinsics, rows, cols, inv_s, config, bound,
                       generator)
    return r["z_depth"]
