"""SDF training samples of the training shapes: jittered surface points + uniform, exact distances.

Signed distances come from Open3D's ``RaycastingScene.compute_signed_distance`` (exact
distance to the triangles; the sign from ray parity, exact for the watertight procedural
meshes). Samples are cached per shape under :func:`default_cache_dir` (never in the repo).
"""

from __future__ import annotations

import os
import zlib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import open3d as o3d
import trimesh

from reconstruct.files import written_atomically
from reconstruct.geometry.surface import sample_triangles
from reconstruct.methods.touchsdf.config import CODE_VERSION, SampleConfig
from tactbench.errors import TactbenchError
from tactbench.shapes import make_shape, train_seeds


def default_cache_dir() -> Path:
    """``$TACTBENCH_CACHE/sdf``, else ``$XDG_CACHE_HOME/tactbench/sdf``, else ~/.cache/..."""
    env = os.environ.get("TACTBENCH_CACHE")
    if env:
        return Path(env).expanduser() / "sdf"
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base).expanduser() / "tactbench" / "sdf"


def training_seeds(n_shapes: int) -> list[int]:
    """The first ``n_shapes`` training seeds (never benchmark seeds)."""
    seeds = train_seeds()
    if not 1 <= n_shapes <= len(seeds):
        raise TactbenchError(f"n_shapes must be 1..{len(seeds)}, got {n_shapes}")
    return list(seeds[:n_shapes])


def sample_surface(mesh: trimesh.Trimesh, n: int, rng: np.random.Generator
                   ) -> tuple[np.ndarray, np.ndarray]:
    """``n`` area-weighted surface points (n,3) and their face normals (n,3), float64."""
    pts, face = sample_triangles(np.asarray(mesh.triangles, dtype=np.float64), n, rng)
    return pts, np.asarray(mesh.face_normals, dtype=np.float64)[face]


def signed_distance(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Exact signed distance (N,) float32 of (N,3) points to a watertight mesh (negative inside)."""
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.asarray(mesh.vertices, dtype=np.float32)),
                        o3d.core.Tensor(np.asarray(mesh.faces, dtype=np.uint32)))
    q = o3d.core.Tensor(np.ascontiguousarray(points, dtype=np.float32))
    return scene.compute_signed_distance(q).numpy().astype(np.float32)


def sample_sdf(mesh: trimesh.Trimesh, config: SampleConfig, seed: int | list[int]
               ) -> tuple[np.ndarray, np.ndarray]:
    """DeepSDF samples of a normalised watertight mesh: points (N,3) and SDF (N,), float32.

    ``(1 - uniform_fraction) / 2`` of the samples are surface points plus N(0, sigma_small^2 I)
    jitter, as many with sigma_large, the rest uniform in the cube; order is shuffled.
    """
    rng = np.random.default_rng(seed)
    n = int(config.n_samples)
    n_uni = int(round(n * config.uniform_fraction))
    n_near = n - n_uni
    surf, _ = sample_surface(mesh, n_near, rng)
    sigma = np.where(np.arange(n_near) < n_near // 2, config.sigma_small, config.sigma_large)
    near = surf + rng.normal(size=(n_near, 3)) * sigma[:, None]
    uni = rng.uniform(-config.extent, config.extent, size=(n_uni, 3))
    pts = np.concatenate([near, uni])[rng.permutation(n)].astype(np.float32)
    return pts, signed_distance(mesh, pts)


def shape_rng_seed(category: str, shape_seed: int) -> list[int]:
    """Seed of the sample generator of one shape (fixed by category and shape seed)."""
    return [int(shape_seed), zlib.crc32(category.encode("ascii")), 7]


def cached_samples(
    category: str, shape_seed: int, config: SampleConfig, cache_dir: Path | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Samples of ``make_shape(category, shape_seed)``, read from or written to the cache."""
    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    path = folder / category / f"{CODE_VERSION}_{config.key()}" / f"{shape_seed}.npz"
    if path.is_file():
        try:
            with np.load(path) as f:
                return f["points"], f["sdf"]
        except (OSError, KeyError, ValueError):
            pass  # a broken cache file is simply recomputed
    pts, sdf = sample_sdf(make_shape(category, shape_seed), config,
                          shape_rng_seed(category, shape_seed))
    with written_atomically(path, ".npz") as tmp:
        np.savez(tmp, points=pts, sdf=sdf)
    return pts, sdf


def category_samples(
    category: str,
    seeds: list[int],
    config: SampleConfig,
    cache_dir: Path | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> np.ndarray:
    """(S, N, 4) float32 [x, y, z, sdf] of the shapes ``seeds`` of ``category``."""
    out = np.empty((len(seeds), config.n_samples, 4), dtype=np.float32)
    for i, s in enumerate(seeds):
        pts, sdf = cached_samples(category, s, config, cache_dir)
        out[i, :, :3], out[i, :, 3] = pts, sdf
        if progress is not None:
            progress(i + 1, len(seeds))
    return out
