"""Mesh extraction: marching cubes (scikit-image) of an SDF over the bound cube, world metres."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
import trimesh
from torch import Tensor

from reconstruct.geometry.bound import SceneBound
from tactbench.errors import TactbenchError


def _grid_axes(bound: SceneBound, resolution: int, chunk: int) -> tuple[Tensor, ...]:
    """The float64 vertex coordinates of a ``resolution``-vertex grid along each cube axis
    (after checking ``resolution`` and the evaluation ``chunk``)."""
    if int(resolution) < 2:
        raise TactbenchError(f"marching-cubes resolution must be >= 2, got {resolution}")
    if int(chunk) < 1:
        raise TactbenchError(f"extraction chunk must be >= 1, got {chunk}")
    lo, hi = bound.cube()
    return tuple(torch.linspace(float(lo[d]), float(hi[d]), resolution, dtype=torch.float64)
                 for d in range(3))


def _evaluate(sdf_fn: Callable[[Tensor], Tensor], points: Tensor, chunk: int) -> np.ndarray:
    """(M,) float32 SDF values of float32 (M, 3) ``points``, ``chunk`` at a time; finite."""
    out = np.empty(len(points), dtype=np.float32)
    with torch.no_grad():
        for s in range(0, len(points), chunk):
            v = sdf_fn(points[s : s + chunk])
            out[s : s + len(v)] = torch.as_tensor(v).detach().reshape(-1).float().cpu().numpy()
    if not np.all(np.isfinite(out)):
        raise TactbenchError(
            "the SDF returned NaN or infinite values inside the bound; the optimisation "
            "diverged: lower the learning rates or the loss weights"
        )
    return out


def _points(axes: tuple[Tensor, ...], index: np.ndarray) -> Tensor:
    """float32 (M, 3) grid points of the (M, 3) vertex indices ``index``."""
    idx = torch.as_tensor(index)
    return torch.stack([axes[d][idx[:, d]] for d in range(3)], 1).float()


def sample_grid(
    sdf_fn: Callable[[Tensor], Tensor],
    bound: SceneBound,
    resolution: int = 128,
    chunk: int = 65536,
) -> np.ndarray:
    """SDF values (res, res, res) float32 on the vertices of a regular grid over the bound cube.

    Vertex (i, j, k) is at ``centre - radius + (i, j, k) * 2 radius / (res - 1)`` (metres).
    ``sdf_fn`` gets float32 (M, 3) world points (M <= chunk) and returns (M,) metres.
    """
    res = int(resolution)
    axes = _grid_axes(bound, res, chunk)
    grid = torch.stack(torch.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3).float()
    return _evaluate(sdf_fn, grid, int(chunk)).reshape(res, res, res)


def sample_grid_near(
    sdf_fn: Callable[[Tensor], Tensor],
    bound: SceneBound,
    resolution: int = 128,
    level: float = 0.0,
    lipschitz: float = 3.0,
    chunk: int = 65536,
    margin: float = 0.0,
) -> np.ndarray:
    """:func:`sample_grid` evaluated exactly only where the ``level`` set may pass.

    The SDF is first sampled on every second vertex; a coarse cell (2 x 2 x 2 fine cells)
    whose largest ``|f - level|`` at a corner exceeds ``lipschitz`` x its diagonal (+
    ``margin`` metres) has no crossing (for a field whose gradient norm stays below
    ``lipschitz``) and no value within ``margin`` of ``level``; its fine vertices take the
    value of their nearest coarse vertex (same sign). Every other vertex is evaluated, so
    marching cubes at ``level`` gives the same mesh as on the full grid, at about a quarter of
    the evaluations.
    """
    res = int(resolution)
    if res < 5:
        return sample_grid(sdf_fn, bound, res, chunk)
    axes = _grid_axes(bound, res, chunk)
    ci = np.unique(np.r_[np.arange(0, res, 2), res - 1])  # coarse vertex indices per axis
    cidx = np.stack(np.meshgrid(ci, ci, ci, indexing="ij"), -1).reshape(-1, 3)
    nc = len(ci)
    coarse = _evaluate(sdf_fn, _points(axes, cidx), int(chunk)).reshape(nc, nc, nc)
    step = 2.0 * bound.radius / (res - 1)
    d = np.abs(coarse - level)
    far = np.max([d[a:nc - 1 + a, b:nc - 1 + b, c:nc - 1 + c]
                  for a in (0, 1) for b in (0, 1) for c in (0, 1)], axis=0)
    near = far <= lipschitz * np.sqrt(3.0) * 2.0 * step + margin  # (nc-1)^3 cells that may cross
    # fine vertex v lies in coarse cell c when ci[c] <= v <= ci[c + 1]
    v = np.arange(res)
    member = ((ci[:-1][None] <= v[:, None]) & (v[:, None] <= ci[1:][None])).astype(np.float32)
    need = np.einsum("ia,jb,kc,abc->ijk", member, member, member, near.astype(np.float32),
                     optimize=True) > 0
    nearest = (v + 1) // 2  # per fine vertex, a coarse one that is a corner of all its cells
    vol = coarse[np.ix_(nearest, nearest, nearest)].copy()
    fine = np.argwhere(need)
    vol[need] = _evaluate(sdf_fn, _points(axes, fine), int(chunk))
    return vol


def extract_mesh(
    sdf_fn: Callable[[Tensor], Tensor],
    bound: SceneBound,
    resolution: int = 128,
    chunk: int = 65536,
    largest_only: bool = False,
    level: float = 0.0,
) -> trimesh.Trimesh:
    """Zero level set of ``sdf_fn`` over the bound cube as a world-frame triangle mesh (metres).

    sdf_fn: (M, 3) float32 world metres -> (M,) metres, negative inside (e.g. ``field.sdf``).
    Faces are wound so their normals point towards increasing SDF (outward). A field with no
    zero crossing in the cube gives an empty Trimesh (the caller decides what to do). Surfaces
    that reach the cube's faces are left open there. ``largest_only`` keeps the connected
    component with the most faces.
    """
    vol = sample_grid_near(sdf_fn, bound, resolution, level, chunk=chunk)
    step = 2.0 * bound.radius / (vol.shape[0] - 1)
    mesh = mesh_volume(vol, bound.centre - bound.radius, step, level)
    if len(mesh.faces) == 0:
        return mesh
    if _winding_inward(mesh, sdf_fn, step):
        mesh.invert()
    return keep_components(mesh, 1.0) if largest_only else mesh


def mesh_volume(vol: np.ndarray, origin: np.ndarray | float, step: float, level: float = 0.0
                ) -> trimesh.Trimesh:
    """Marching cubes of a regular grid of SDF values ``vol`` (R, R, R), vertex (i, j, k) at
    ``origin + step * (i, j, k)``; empty when the grid is not finite or has no crossing of
    ``level``. skimage's "descent" winding: outward faces for a field negative inside."""
    from skimage.measure import marching_cubes

    if not (np.isfinite(vol).all() and vol.min() < level < vol.max()):
        return trimesh.Trimesh()
    verts, faces, _, _ = marching_cubes(vol, level=level, spacing=(step, step, step))
    verts = verts.astype(np.float64) + origin
    mesh = trimesh.Trimesh(vertices=verts, faces=faces.astype(np.int64), process=True)
    return mesh if len(mesh.faces) else trimesh.Trimesh()


def keep_components(mesh: trimesh.Trimesh, min_fraction: float) -> trimesh.Trimesh:
    """``mesh`` without the connected components that have fewer faces than ``min_fraction`` x
    the largest one's (1: the largest alone; 0: all)."""
    if min_fraction <= 0 or len(mesh.faces) == 0:
        return mesh
    parts = mesh.split(only_watertight=False)
    if len(parts) <= 1:
        return mesh
    if min_fraction >= 1:
        return max(parts, key=lambda m: len(m.faces))
    most = max(len(p.faces) for p in parts)
    keep = [p for p in parts if len(p.faces) >= min_fraction * most]
    return keep[0] if len(keep) == 1 else trimesh.util.concatenate(keep)


def _winding_inward(
    mesh: trimesh.Trimesh, sdf_fn: Callable[[Tensor], Tensor], step: float, samples: int = 4096
) -> bool:
    """True when the face normals point towards decreasing SDF (checked on up to 4096 faces)."""
    n = len(mesh.faces)
    pick = np.linspace(0, n - 1, min(n, samples)).astype(np.int64)
    centres = mesh.triangles_center[pick]
    normals = mesh.face_normals[pick]
    h = 0.25 * step
    pts = np.concatenate((centres + h * normals, centres - h * normals))
    with torch.no_grad():
        v = torch.as_tensor(sdf_fn(torch.as_tensor(pts, dtype=torch.float32)))
    v = v.detach().reshape(-1).double().cpu().numpy()
    diff = v[: len(pick)] - v[len(pick) :]
    return bool(np.sum(np.sign(diff)) < 0)
