"""Triangle-mesh helpers: area-weighted samples (numpy, float64), face normals and face
adjacency (torch)."""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor


def triangle_areas(tri: np.ndarray) -> np.ndarray:
    """(F,) areas of the triangles ``tri`` (F, 3, 3)."""
    return 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)


def sample_triangles(tri: np.ndarray, n: int, rng: np.random.Generator
                     ) -> tuple[np.ndarray, np.ndarray]:
    """``n`` points uniform over the area of the triangles ``tri`` (F, 3, 3) and their face
    indices (n,). Draw order from ``rng``: faces (by area), then the two barycentric
    coordinates (reflected into the triangle when they sum above 1)."""
    area = triangle_areas(tri)
    face = rng.choice(len(tri), n, p=area / area.sum())
    a, b = rng.random((2, n, 1))
    flip = (a + b) > 1
    a, b = np.where(flip, 1 - a, a), np.where(flip, 1 - b, b)
    t = tri[face]
    return t[:, 0] + a * (t[:, 1] - t[:, 0]) + b * (t[:, 2] - t[:, 0]), face


def face_normals(verts: Tensor, faces: Tensor) -> Tensor:
    """(F, 3) face normals (not normalised: length twice the area) of ``faces`` (F, 3) over
    ``verts`` (V, 3), pointing out of counter-clockwise faces."""
    tri = verts[faces]
    return torch.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0], dim=1)


def face_adjacency(faces: Tensor) -> Tensor:
    """(E, 2) int64 pairs of faces of ``faces`` (F, 3) that share an edge; an edge shared by
    more than two faces (non-manifold) pairs its first two."""
    edges = torch.sort(faces[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2), dim=1).values
    keys = edges[:, 0] * (int(faces.max()) + 1 if len(faces) else 1) + edges[:, 1]
    order = torch.argsort(keys, stable=True)
    same = keys[order[1:]] == keys[order[:-1]]
    return torch.stack((order[:-1][same], order[1:][same]), 1) // 3
