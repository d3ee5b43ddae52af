"""One Open3D ray-casting scene per object, and a numpy-facing ray cast.

Open3D (Embree) finds the face each ray hits; the distance and the normal are recomputed from
the face's float64 vertices (:mod:`tactbench.contact.exact_hits`), the same on every CPU.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d
import trimesh

from tactbench.contact.exact_hits import face_frames, face_normals, refine_hits, vertex_faces
from tactbench.contact.ray_grids import classify_hits
from tactbench.errors import TactbenchError


@dataclass(frozen=True)
class Hits:
    """First intersections of N rays.

    Attributes:
        t: (N,) float64 ray parameter of the hit (in units of the direction length), inf = miss.
        normal: (N, 3) float32 unit face normal of the hit, turned to face the ray origin
            (zeros on a miss).
        face: (N,) int64 index of the face hit, -1 = miss.
        surface: (N,) bool: the hit counts as the object's surface seen from outside: a front
            face of a closed mesh, or any face of an open (non-watertight) mesh.
        inside: (N,) bool: a closed mesh was hit from behind, i.e. the ray started inside it.
    """

    t: np.ndarray
    normal: np.ndarray
    surface: np.ndarray
    inside: np.ndarray
    face: np.ndarray


class Scene:
    """An Open3D ``RaycastingScene`` over one mesh, built once and reused for every touch.

    ``closed`` is True when the mesh is a consistently oriented closed volume (trimesh
    ``is_volume``); then back-face hits mean "the ray started inside the object". An open mesh
    is treated as two-sided: every hit is surface and its normal is turned towards the ray.
    """

    def __init__(self, mesh: trimesh.Trimesh) -> None:
        vertices = np.asarray(mesh.vertices, dtype=np.float64)
        faces = np.asarray(mesh.faces)
        if len(faces) == 0 or len(vertices) == 0:
            raise TactbenchError("mesh has no faces; export it with its faces or pick another file")
        if not np.isfinite(vertices).all():
            raise TactbenchError("mesh has non-finite vertices; repair it or pick another file")
        if faces.min() < 0 or faces.max() >= len(vertices):
            raise TactbenchError(
                "mesh faces index missing vertices; repair it or pick another file"
            )
        self.closed = bool(mesh.is_volume)
        self._faces = np.ascontiguousarray(faces, dtype=np.int64)
        self._v0, self._e1, self._e2, normals = face_frames(vertices, self._faces)
        self._normals = normals.astype(np.float32)
        self._ring = vertex_faces(self._faces, len(vertices))
        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(
            o3d.core.Tensor.from_numpy(np.ascontiguousarray(vertices, dtype=np.float32)),
            o3d.core.Tensor.from_numpy(np.ascontiguousarray(faces, dtype=np.uint32)),
        )

    def cast(self, origins: np.ndarray, directions: np.ndarray) -> Hits:
        """Cast rays ``origins`` + t * ``directions`` in the world frame.

        Args:
            origins: (N, 3) or (3,) ray origins.
            directions: (N, 3) or (3,) directions (need not be unit; t is in their length).
        """
        origins = np.asarray(origins, dtype=np.float32)
        directions = np.asarray(directions, dtype=np.float32)
        n = max(len(origins) if origins.ndim == 2 else 1,
                len(directions) if directions.ndim == 2 else 1)
        rays = np.empty((n, 6), dtype=np.float32)
        rays[:, :3] = origins
        rays[:, 3:] = directions
        return self.cast_rays(rays)

    def cast_rays(self, rays: np.ndarray) -> Hits:
        """Cast (N, 6) float32 rays (origin, direction), as ``ray_grids`` builds them."""
        out = self._scene.cast_rays(o3d.core.Tensor.from_numpy(rays))
        prim = out["primitive_ids"].numpy()
        t = np.empty(len(prim))
        face = np.empty(len(prim), dtype=np.int64)
        refine_hits(prim, rays, self._faces, self._v0, self._e1, self._e2, *self._ring, t,
                    face)
        normal = np.empty((len(prim), 3), dtype=np.float32)
        face_normals(face, self._normals, normal)
        surface = np.empty(len(t), dtype=bool)
        inside = np.empty(len(t), dtype=bool)
        classify_hits(t, normal, rays, self.closed, surface, inside)
        return Hits(t=t, normal=normal, surface=surface, inside=inside, face=face)
