"""Ray-triangle hits recomputed in float64, so that a touch has the same bits on every CPU.

Embree (inside Open3D) runs different SIMD kernels per CPU (SSE, AVX2, AVX-512) and computes
the hit distance with an approximate reciprocal refined by one Newton step, so ``t_hit`` and the
face normal differ in their last bits between an AVX2 and an AVX-512 machine, and at a shared
edge the two machines may report either neighbouring face. Those bits decide contact masks at
their threshold and, through them, which touches are kept. Here Embree only finds the face; the
distance and the normal come from that face's float64 vertices (Möller-Trumbore, separate
multiplies and adds in a fixed order: numba does not fuse them into FMAs). A ray closer than
``EDGE`` (in barycentric coordinates) to an edge of Embree's face is intersected again with
every face around that face's vertices, and the nearest face that contains it in float64 wins
(ties: the lower index), whichever neighbour Embree reported.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from tactbench.vec import norm

EDGE = 1e-5
"""Barycentric distance to an edge below which Embree's choice of face is checked."""
INSIDE = -1e-9
"""Smallest barycentric coordinate that still counts as inside a face in the search around an
edge: a ray exactly on a shared edge is inside both faces, never inside neither."""
MISS = np.uint32(0xFFFFFFFF)
"""Open3D's primitive id of a ray that hit nothing."""


def face_frames(vertices: np.ndarray, faces: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per face (F, 3) float64: first vertex, the two edges from it, the unit normal."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    v0 = v[f[:, 0]]
    e1, e2 = v[f[:, 1]] - v0, v[f[:, 2]] - v0
    n = np.stack([e1[:, 1] * e2[:, 2] - e1[:, 2] * e2[:, 1],
                  e1[:, 2] * e2[:, 0] - e1[:, 0] * e2[:, 2],
                  e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]], axis=1)
    length = norm(n)
    n = n / np.where(length > 0, length, 1.0)[:, None]
    return np.ascontiguousarray(v0), np.ascontiguousarray(e1), np.ascontiguousarray(e2), n


def vertex_faces(faces: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """The faces around every vertex as CSR arrays (start (V+1,), face ids (3F,)), int64."""
    flat = np.asarray(faces, dtype=np.int64).ravel()
    order = np.argsort(flat, kind="stable")
    start = np.zeros(n_vertices + 1, dtype=np.int64)
    np.cumsum(np.bincount(flat, minlength=n_vertices), out=start[1:])
    return start, order // 3


@njit(cache=True, nogil=True)
def face_normals(face, normals, out):  # pragma: no cover - compiled
    """``out`` (N, 3) float32: the unit normal of each ray's face, zeros where ``face`` is -1."""
    for i in range(face.shape[0]):
        for k in range(3):
            out[i, k] = normals[face[i], k] if face[i] >= 0 else np.float32(0.0)


@njit(cache=True, nogil=True)
def _intersect(ray, v0, e1, e2):  # pragma: no cover - compiled
    """(t, smallest barycentric) of the ray (6,) float32 with one triangle; (inf, -1) when
    parallel. Explicit float64 operations in a fixed order."""
    ox, oy, oz = np.float64(ray[0]), np.float64(ray[1]), np.float64(ray[2])
    dx, dy, dz = np.float64(ray[3]), np.float64(ray[4]), np.float64(ray[5])
    px = dy * e2[2] - dz * e2[1]
    py = dz * e2[0] - dx * e2[2]
    pz = dx * e2[1] - dy * e2[0]
    det = (e1[0] * px + e1[1] * py) + e1[2] * pz
    if det == 0.0:
        return np.inf, -1.0
    inv = 1.0 / det
    sx, sy, sz = ox - v0[0], oy - v0[1], oz - v0[2]
    u = ((sx * px + sy * py) + sz * pz) * inv
    qx = sy * e1[2] - sz * e1[1]
    qy = sz * e1[0] - sx * e1[2]
    qz = sx * e1[1] - sy * e1[0]
    v = ((dx * qx + dy * qy) + dz * qz) * inv
    t = ((e2[0] * qx + e2[1] * qy) + e2[2] * qz) * inv
    return t, min(u, v, 1.0 - u - v)


@njit(cache=True, nogil=True)
def refine_hits(prim, rays, faces, v0, e1, e2, ring_start, ring, t_out, face_out
                ):  # pragma: no cover - compiled
    """Fill ``t_out`` (N,) float64 (inf: miss) and ``face_out`` (N,) int64 (-1: miss) from
    Embree's face ids ``prim`` (N,) uint32 (``MISS``: none) of ``rays`` (N, 6) (module
    docstring)."""
    for i in range(prim.shape[0]):
        t_out[i], face_out[i] = np.inf, -1
        if prim[i] == MISS:
            continue
        f = np.int64(prim[i])
        t, inside = _intersect(rays[i], v0[f], e1[f], e2[f])
        if inside >= EDGE and t > 0.0:
            t_out[i], face_out[i] = t, f
            continue
        for k in range(3):
            vert = faces[f, k]
            for j in range(ring_start[vert], ring_start[vert + 1]):
                g = ring[j]
                t, inside = _intersect(rays[i], v0[g], e1[g], e2[g])
                if inside >= INSIDE and t > 0.0 and (
                        t < t_out[i] or (t == t_out[i] and g < face_out[i])):
                    t_out[i], face_out[i] = t, g
