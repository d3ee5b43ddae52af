"""A differentiable triangle-mesh renderer on the CPU: Open3D ray casting for visibility, torch
for the values (stage 2's stand-in for nvdiffrast).

``rasterise(verts, faces, origins, directions)`` casts the rays against a detached copy of the
mesh (Open3D's Embree ``RaycastingScene``) to find which triangle each ray hits first, then
recomputes the hit in torch by the Moller-Trumbore ray-triangle intersection of that triangle.
The hit distance ``t``, its barycentric coordinates and the interpolated vertex normal are
therefore differentiable in the vertex positions: moving a triangle along a ray moves ``t``,
tilting it turns the normal. Which triangle a pixel sees is not differentiable: at silhouettes
there is no gradient that grows or shrinks the covered area (nvdiffrast without its
antialiasing pass behaves the same), so a ray that misses the mesh gives no gradient at all.
``closest_points`` does the same for the nearest surface point of query points.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import open3d as o3d
import torch
import torch.nn.functional as F  # noqa: N812 - the usual alias
from torch import Tensor

from reconstruct.geometry.surface import face_normals


class Hits(NamedTuple):
    """Per ray: hit (N,) bool; t (N,) distance along the unit ray (0 where missed); normal
    (N, 3) unit interpolated vertex normal (0 where missed); face (N,) int64 (-1: missed)."""

    hit: Tensor
    t: Tensor
    normal: Tensor
    face: Tensor


def vertex_normals(verts: Tensor, faces: Tensor) -> Tensor:
    """(V, 3) unit area-weighted vertex normals of a mesh with outward winding."""
    face_n = face_normals(verts, faces)
    out = torch.zeros_like(verts).index_add_(0, faces.reshape(-1), face_n.repeat_interleave(3, 0))
    return F.normalize(out, dim=1, eps=1e-20)


def mesh_scene(verts: Tensor, faces: Tensor) -> o3d.t.geometry.RaycastingScene:
    """An Open3D ray-casting scene of a detached float32 copy of the mesh (reuse it for every
    query of the same vertices)."""
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(verts.detach().cpu().numpy().astype(np.float32)),
        o3d.core.Tensor(faces.cpu().numpy().astype(np.uint32)))
    return scene


def first_faces(scene: o3d.t.geometry.RaycastingScene, origins: Tensor, directions: Tensor
                ) -> Tensor:
    """(N,) int64 index of the first face each ray meets (-1: none); not differentiable."""
    rays = torch.cat((origins, directions), 1).detach().cpu().numpy().astype(np.float32)
    ids = scene.cast_rays(o3d.core.Tensor(rays))["primitive_ids"].numpy()
    face = ids.astype(np.int64)
    face[ids == o3d.t.geometry.RaycastingScene.INVALID_ID] = -1
    return torch.from_numpy(face)


def ray_triangle(origins: Tensor, directions: Tensor, tri: Tensor
                 ) -> tuple[Tensor, Tensor, Tensor]:
    """Moller-Trumbore: distance ``t`` (N,) and barycentrics ``u``, ``v`` (N,) of rays (N, 3)
    against the planes of triangles ``tri`` (N, 3, 3); the point is ``(1-u-v) a + u b + v c``."""
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    p = torch.cross(directions, e2, dim=1)
    det = (e1 * p).sum(1)
    det = torch.where(det.abs() < 1e-30, torch.full_like(det, 1e-30), det)
    s = origins - tri[:, 0]
    q = torch.cross(s, e1, dim=1)
    return (e2 * q).sum(1) / det, (s * p).sum(1) / det, (directions * q).sum(1) / det


def rasterise(verts: Tensor, faces: Tensor, origins: Tensor, directions: Tensor,
              normals: Tensor | None = None,
              scene: o3d.t.geometry.RaycastingScene | None = None) -> Hits:
    """First hits of rays ``origins`` / unit ``directions`` (N, 3) on the mesh ``verts`` (V, 3)
    / ``faces`` (F, 3) (module docstring). ``normals``: (V, 3) vertex normals to interpolate
    (default :func:`vertex_normals`); ``scene``: :func:`mesh_scene` of the same mesh."""
    scene = mesh_scene(verts, faces) if scene is None else scene
    face = first_faces(scene, origins, directions)
    hit = face >= 0
    t = verts.new_zeros(len(face))
    normal = verts.new_zeros((len(face), 3))
    if hit.any():
        idx = faces[face[hit]]
        t_hit, u, v = ray_triangle(origins[hit], directions[hit], verts[idx])
        vn = vertex_normals(verts, faces) if normals is None else normals
        n = (1 - u - v)[:, None] * vn[idx[:, 0]] + u[:, None] * vn[idx[:, 1]] \
            + v[:, None] * vn[idx[:, 2]]
        t = t.index_put((hit.nonzero()[:, 0],), t_hit)
        normal = normal.index_put((hit.nonzero()[:, 0],), F.normalize(n, dim=1, eps=1e-20))
    return Hits(hit, t, normal, face)


def closest_points(verts: Tensor, faces: Tensor, query: Tensor,
                   scene: o3d.t.geometry.RaycastingScene | None = None) -> Tensor:
    """(N, 3) the mesh's closest point to each query point (N, 3), differentiable in ``verts``
    (the triangle and barycentrics from Open3D, the point from the current vertices)."""
    scene = mesh_scene(verts, faces) if scene is None else scene
    out = scene.compute_closest_points(
        o3d.core.Tensor(query.detach().cpu().numpy().astype(np.float32)))
    face = torch.from_numpy(out["primitive_ids"].numpy().astype(np.int64))
    uv = torch.from_numpy(out["primitive_uvs"].numpy()).to(verts.dtype)
    tri = verts[faces[face]]
    return (1 - uv.sum(1))[:, None] * tri[:, 0] + uv[:, :1] * tri[:, 1] + uv[:, 1:] * tri[:, 2]
