"""Reference baseline ``poisson``: Open3D screened Poisson surface from the contact points.

The oriented point cloud is every contact pixel's world point with its world normal (the touch
normals, outward), uniformly subsampled. After the Poisson solve the vertices whose density
(octree support) lies below ``density_quantile`` are removed (trimming the surface that Poisson
invents far from any touch), and only the largest connected piece is kept. If nothing usable is
left the method falls back to the convex hull and says so in ``mesh.metadata["notes"]``
(or raises, with ``fallback="fail"``): it never returns an empty mesh silently.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d
import trimesh

from reconstruct.methods.base import BaseMethod, MethodConfig, ProgressCallback, add_note
from reconstruct.methods.hull import convex_hull
from reconstruct.observations import TactileObservations
from tactbench.errors import TactbenchError


@dataclass(frozen=True)
class PoissonConfig(MethodConfig):
    """Settings of the Poisson baseline.

    max_points: oriented contact points fed to the solver (uniform subsample, seeded).
    depth: octree depth of the Poisson solve (resolution ~ object size / 2^depth).
    scale: ratio of the reconstruction cube to the points' bounding cube.
    density_quantile: vertices with density below this quantile are trimmed (0 = keep all).
    min_faces: fewer faces left than this counts as a failed solve (-> fallback).
    fallback: "hull" (convex hull, noted in the result) or "fail" (raise).
    n_threads: solver threads; 1 keeps results identical whatever the machine.
    """

    max_points: int = 30_000
    depth: int = 6
    scale: float = 1.1
    density_quantile: float = 0.1
    min_faces: int = 100
    fallback: str = "hull"
    n_threads: int = 1

    def __post_init__(self) -> None:
        checks = {"max_points": self.max_points >= 1, "depth": 1 <= self.depth <= 12,
                  "scale": self.scale >= 1.0, "density_quantile": 0 <= self.density_quantile < 1,
                  "min_faces": self.min_faces >= 0, "fallback": self.fallback in ("hull", "fail"),
                  "n_threads": self.n_threads >= 1}
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            raise TactbenchError(
                f"poisson setting {bad[0]}={getattr(self, bad[0])!r} is impossible: max_points "
                "and n_threads >= 1, depth 1-12, scale >= 1, density_quantile in [0, 1), "
                "min_faces >= 0, fallback hull or fail")

    @classmethod
    def profiles(cls) -> dict[str, PoissonConfig]:
        return {"cpu-fast": cls(), "paper": cls(max_points=100_000)}


class PoissonMethod(BaseMethod):
    """Screened Poisson from the oriented contact points, density-trimmed, largest piece."""

    name = "poisson"
    config_cls = PoissonConfig

    def reconstruct(
        self,
        obs: TactileObservations,
        prompt: str,
        seed: int,
        config: PoissonConfig,
        progress: ProgressCallback | None = None,
    ) -> trimesh.Trimesh:
        if config.fallback not in ("hull", "fail"):
            raise ValueError(f"PoissonConfig.fallback must be 'hull' or 'fail', "
                             f"got {config.fallback!r}")
        pts, nrm = obs.subsample(config.max_points, seed)
        self.report(progress, 0.0, f"poisson on {len(pts)} oriented points")
        mesh, why = poisson_surface(pts, nrm, config)
        if mesh is not None:
            return mesh
        if config.fallback == "fail":
            raise ValueError(f"Poisson reconstruction failed: {why}")
        try:
            hull = convex_hull(pts)
        except ValueError as exc:
            raise ValueError(f"Poisson reconstruction failed ({why}) and so did the convex-hull "
                             f"fallback ({exc})") from None
        return add_note(hull, f"poisson failed ({why}); fell back to the convex hull")


def poisson_surface(
    points: np.ndarray, normals: np.ndarray, config: PoissonConfig
) -> tuple[trimesh.Trimesh | None, str]:
    """Trimmed, largest-component Poisson mesh of oriented points, or (None, reason)."""
    if len(points) < 10:
        return None, f"only {len(points)} contact points"
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, np.float64)))
    pcd.normals = o3d.utility.Vector3dVector(np.asarray(normals, np.float64))
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        mesh, density = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(
            pcd, depth=config.depth, scale=config.scale, linear_fit=False,
            n_threads=config.n_threads,
        )
    v = np.asarray(mesh.vertices)
    f = np.asarray(mesh.triangles)
    density = np.asarray(density)
    if len(f) == 0:
        return None, "the solver returned no surface"
    if config.density_quantile > 0:
        keep = density >= np.quantile(density, config.density_quantile)
        f = f[keep[f].all(axis=1)]
    out = trimesh.Trimesh(v, f, process=False)
    out.remove_unreferenced_vertices()
    if len(out.faces) == 0:
        return None, "density trimming removed every face"
    pieces = out.split(only_watertight=False)
    if len(pieces) > 1:
        out = max(pieces, key=lambda m: (m.area, len(m.faces)))
    if len(out.faces) < config.min_faces:
        return None, f"only {len(out.faces)} faces left after trimming"
    if not np.isfinite(out.vertices).all():
        return None, "non-finite vertices"
    return trimesh.Trimesh(np.asarray(out.vertices), np.asarray(out.faces), process=False), ""
