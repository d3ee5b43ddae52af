"""Contact candidates: Poisson-disk surface samples and farthest-point ordering."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import trimesh

from tactbench.errors import TactbenchError
from tactbench.vec import norm


def _o3d_seed(seed: int) -> int:
    """Map any non-negative integer seed to Open3D's 31-bit seed range, deterministically."""
    if int(seed) < 0:
        raise TactbenchError(f"seed {seed} is negative; use a seed >= 0")
    return int(np.random.SeedSequence(int(seed)).generate_state(1)[0] & 0x7FFFFFFF)


def poisson_disk_candidates(
    mesh: trimesh.Trimesh, n: int, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """``n`` blue-noise surface points of ``mesh`` and the outward normals of their faces.

    Open3D's Yuksel sample elimination (``sample_points_poisson_disk``, init factor 5) over an
    area-weighted uniform sample. Open3D draws from its global generator, which is re-seeded here
    from ``seed`` right before sampling, so the same mesh and seed give identical points.
    The normals are the mesh's face normals (outward for a well-oriented mesh).

    Returns:
        points (n, 3) float64 and normals (n, 3) float64 unit vectors, in the mesh's frame.
    """
    if n < 1:
        raise TactbenchError(f"asked for {n} contact candidates; ask for at least 1")
    faces = np.asarray(mesh.faces)
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    if len(faces) == 0 or not np.isfinite(vertices).all():
        raise TactbenchError(
            "mesh has no faces or non-finite vertices; export it with its faces and finite "
            "coordinates, or pick another file"
        )
    areas = np.asarray(mesh.area_faces)
    good = areas > 0
    if not good.any():
        raise TactbenchError("mesh has zero surface area; check its scale and faces")
    faces = faces[good]
    normals = np.asarray(mesh.face_normals, dtype=np.float64)[good]
    o3d_mesh = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(vertices),
        o3d.utility.Vector3iVector(np.ascontiguousarray(faces, dtype=np.int32)),
    )
    o3d_mesh.triangle_normals = o3d.utility.Vector3dVector(np.ascontiguousarray(normals))
    o3d.utility.random.seed(_o3d_seed(seed))
    cloud = o3d_mesh.sample_points_poisson_disk(int(n), init_factor=5, use_triangle_normal=True)
    points = np.asarray(cloud.points, dtype=np.float64).copy()
    out_normals = np.asarray(cloud.normals, dtype=np.float64).copy()
    if len(points) != n or len(out_normals) != n:
        raise TactbenchError(
            f"Poisson-disk sampling returned {len(points)} of {n} points; the mesh may be "
            "degenerate: repair it (merge vertices, drop zero-area faces) or pick another file"
        )
    lengths = norm(out_normals)[:, None]
    out_normals = out_normals / np.where(lengths > 0, lengths, 1.0)
    return points, out_normals


def farthest_point_order(points: np.ndarray, start: int = 0) -> np.ndarray:
    """Greedy farthest-point permutation of ``points`` (N, D), beginning with index ``start``.

    Each next index is the point farthest from all already chosen ones (ties: lowest index),
    so every prefix of length k is a 2-approximation of the optimal k-centre covering.

    Returns:
        (N,) int64 permutation of ``range(N)``.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2:
        raise TactbenchError(f"points must be an (N, D) array, got shape {pts.shape}")
    n = len(pts)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    if not 0 <= start < n:
        raise TactbenchError(f"start index {start} is outside 0..{n - 1}")
    order = np.empty(n, dtype=np.int64)
    dist = np.full(n, np.inf)
    current = int(start)
    for i in range(n):
        order[i] = current
        d = np.sum((pts - pts[current]) ** 2, axis=1)
        np.minimum(dist, d, out=dist)
        dist[current] = -1.0  # chosen points never win again (they are at distance 0 anyway)
        if i + 1 < n:
            current = int(np.argmax(dist))
    return order


def fps_distances(points: np.ndarray, order: np.ndarray) -> np.ndarray:
    """Distance of each point of ``order`` to the points chosen before it (first: inf).

    For a farthest-point order this sequence is non-increasing, and entry k + 1 is the
    covering radius of the prefix of length k.
    """
    pts = np.asarray(points, dtype=np.float64)[np.asarray(order)]
    out = np.full(len(pts), np.inf)
    dist = np.full(len(pts), np.inf)
    for i in range(len(pts)):
        out[i] = np.sqrt(dist[i])
        np.minimum(dist, np.sum((pts - pts[i]) ** 2, axis=1), out=dist)
    return out
