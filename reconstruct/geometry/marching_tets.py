"""Differentiable marching tetrahedra (DMTet's surface extraction) in PyTorch.

``marching_tets(positions, sdf, tets)`` returns the triangles of the zero level of an SDF given
at the vertices of a tetrahedral mesh. A surface vertex lies on each tet edge whose end values
change sign, at the linear zero crossing ``(x_a s_b - x_b s_a) / (s_b - s_a)``, so its position
is differentiable in both the SDF values and the (deformed) vertex positions. A tet with one
vertex on the other side gives one triangle, with two on each side a quad (two triangles).
Faces are wound outward (towards positive SDF). Edges shared by tets give one shared vertex, so
the result is an indexed, connected mesh.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

from reconstruct.geometry.surface import face_normals

TET_EDGES = ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))
_TET_EDGES = torch.tensor(TET_EDGES)  # (6, 2)
_EDGE_OF = {frozenset(e): i for i, e in enumerate(TET_EDGES)}


def _triangle_table() -> tuple[Tensor, Tensor]:
    """(16, 2, 3) local edge indices of the (up to two) triangles of each sign pattern (bit i:
    tet vertex i inside) and (16,) their count. Winding is fixed later from the geometry."""
    table = torch.full((16, 2, 3), -1, dtype=torch.long)
    count = torch.zeros(16, dtype=torch.long)
    for code in range(16):
        inside = [i for i in range(4) if code >> i & 1]
        outside = [i for i in range(4) if not code >> i & 1]
        if len(inside) in (1, 3):
            lone = inside[0] if len(inside) == 1 else outside[0]
            edges = [_EDGE_OF[frozenset((lone, j))] for j in range(4) if j != lone]
            table[code, 0] = torch.tensor(edges)
            count[code] = 1
        elif len(inside) == 2:
            (a, b), (c, d) = inside, outside
            ac, ad, bd, bc = (_EDGE_OF[frozenset(e)] for e in ((a, c), (a, d), (b, d), (b, c)))
            table[code] = torch.tensor([[ac, ad, bd], [ac, bd, bc]])
            count[code] = 2
    return table, count


TRIANGLE_TABLE, TRIANGLE_COUNT = _triangle_table()


class TetSurface(NamedTuple):
    """verts (N, 3) differentiable surface vertices; faces (F, 3) int64, outward winding."""

    verts: Tensor
    faces: Tensor


def marching_tets(positions: Tensor, sdf: Tensor, tets: Tensor) -> TetSurface:
    """The zero level of ``sdf`` (V,) over the tetrahedra ``tets`` (T, 4) with vertex
    ``positions`` (V, 3) (module docstring); an empty surface when no tet changes sign."""
    inside = sdf < 0
    code = (inside[tets].long() << torch.arange(4)).sum(1)
    crossing = TRIANGLE_COUNT[code] > 0
    tets, code = tets[crossing], code[crossing]
    if len(tets) == 0:
        return TetSurface(positions.new_zeros((0, 3)), torch.zeros((0, 3), dtype=torch.long))
    pairs = tets[:, _TET_EDGES]  # (T, 6, 2)
    pairs = torch.sort(pairs, dim=-1).values
    n = positions.shape[0]
    keys = pairs[..., 0] * n + pairs[..., 1]  # (T, 6)
    uniq, edge_id = torch.unique(keys.reshape(-1), return_inverse=True)
    a, b = uniq // n, uniq % n
    cuts = inside[a] != inside[b]
    vert_of_edge = torch.cumsum(cuts.long(), 0) - 1  # index among the cut edges
    a, b = a[cuts], b[cuts]
    sa, sb = sdf[a, None], sdf[b, None]
    verts = (positions[a] * sb - positions[b] * sa) / (sb - sa)
    tri = TRIANGLE_TABLE[code]  # (T, 2, 3)
    keep = tri[..., 0] >= 0
    tet_of_tri = torch.arange(len(tets))[:, None].expand(-1, 2)[keep]
    local_edges = tri[keep]  # (F, 3)
    faces = vert_of_edge[edge_id.reshape(-1, 6)[tet_of_tri[:, None], local_edges]]
    faces = _outward(faces, verts.detach(), positions.detach(), tets[tet_of_tri], inside)
    return TetSurface(verts, faces)


def _outward(faces: Tensor, verts: Tensor, positions: Tensor, face_tets: Tensor,
             inside: Tensor) -> Tensor:
    """``faces`` with each flipped whose normal points from its tet's outside vertices towards
    its inside ones."""
    normal = face_normals(verts, faces)
    corner = positions[face_tets]  # (F, 4, 3)
    w_in = inside[face_tets].to(corner.dtype)[..., None]
    c_in = (corner * w_in).sum(1) / w_in.sum(1)
    c_out = (corner * (1 - w_in)).sum(1) / (1 - w_in).sum(1)
    flip = (normal * (c_out - c_in)).sum(1) < 0
    return torch.where(flip[:, None], faces[:, [0, 2, 1]], faces)
