"""Marching cubes of a decoded shape and a small exact EMD for training diagnostics."""

from __future__ import annotations

import numpy as np
import torch
import trimesh
from scipy.optimize import linear_sum_assignment
from scipy.spatial.distance import cdist

from reconstruct.geometry.extract import keep_components, mesh_volume
from reconstruct.methods.touchsdf.data import sample_surface
from reconstruct.methods.touchsdf.model import Decoder

EXTENT = 0.55
"""Half side of the normalised cube that is meshed (shapes lie inside [-0.5, 0.5]^3)."""


def decode_grid(decoder: Decoder, code: np.ndarray | torch.Tensor, resolution: int,
                extent: float = EXTENT, chunk: int = 2048) -> np.ndarray:
    """SDF (R, R, R) float32 at the vertices of a regular grid over [-extent, extent]^3.

    ``chunk`` points go through the decoder at a time: small chunks stay in the CPU cache
    (2048 was ~2.5x faster than 65536 on one thread).
    """
    z = torch.as_tensor(np.asarray(code, dtype=np.float32)) if not torch.is_tensor(code) else code
    z = z.detach().float()
    ax = torch.linspace(-extent, extent, int(resolution))
    grid = torch.stack(torch.meshgrid(ax, ax, ax, indexing="ij"), -1).reshape(-1, 3)
    out = np.empty(len(grid), dtype=np.float32)
    with torch.no_grad():
        for s in range(0, len(grid), chunk):
            out[s:s + chunk] = decoder(z, grid[s:s + chunk]).numpy()
    return out.reshape((int(resolution),) * 3)


def grid_mesh(vol: np.ndarray, extent: float = EXTENT, min_component: float = 0.0
              ) -> trimesh.Trimesh:
    """Zero level set of a grid from :func:`decode_grid`, normalised frame, outward faces.

    Empty Trimesh when the grid has no sign change. Connected components with fewer faces
    than ``min_component`` x the largest one's are dropped (the decoder's floaters); 0 keeps
    everything, 1 only the largest.
    """
    mesh = mesh_volume(vol, -extent, 2 * extent / (vol.shape[0] - 1))
    return keep_components(mesh, min_component)


def decode_mesh(decoder: Decoder, code: np.ndarray | torch.Tensor, resolution: int = 96,
                min_component: float = 0.0) -> trimesh.Trimesh:
    """Mesh of the decoded shape ``code`` in the normalised frame (may be empty)."""
    return grid_mesh(decode_grid(decoder, code, resolution), EXTENT, min_component)


def emd_meshes(a: trimesh.Trimesh, b: trimesh.Trimesh, n: int = 1024, seed: int = 0) -> float:
    """Exact EMD (mean matched distance) between ``n`` surface samples of each mesh.

    A diagnostic for training (the benchmark's own metric lives in tactbench.eval: 2048
    points, the ground truth's normalisation); inf when either mesh is empty.
    """
    if len(a.faces) == 0 or len(b.faces) == 0:
        return float("inf")
    rng = np.random.default_rng(seed)
    pa, _ = sample_surface(a, n, rng)
    pb, _ = sample_surface(b, n, rng)
    cost = cdist(pa, pb)
    r, c = linear_sum_assignment(cost)
    return float(cost[r, c].mean())
