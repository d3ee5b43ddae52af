"""Shape metrics of the TouchSDF protocol (EMD, Chamfer, F-score) in the normalised frame.

Both meshes are sampled on their surfaces (area-weighted, seeded) after mapping them into the
ground truth's own normalised frame: ``x_n = (x_world - c) / s`` where ``c`` is the centre of the
ground truth's axis-aligned bounding box and ``s`` its diagonal (ShapeNet ``model_normalized``
convention, so a ground truth stored as ``normalised * scale`` maps back exactly). Formulas are in
docs/metrics.md. A prediction that cannot be scored (empty, non-finite, absurdly large) yields a
:class:`MetricResult` with ``ok=False`` and a reason, never an exception.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import trimesh
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist

from tactbench.eval.assignment import exact_assignment

METRIC_NAMES = ("emd", "chamfer_l2", "chamfer_l1", "fscore")


@dataclass(frozen=True)
class MetricConfig:
    """Settings of the evaluation protocol (defaults = TouchSDF / the paper's Table 1).

    n_points: surface samples per mesh (2048).
    seed: base seed of the surface sampling; ground truth and prediction use independent
        streams derived from it (so the same mesh sampled twice gives two different point sets).
    fscore_tau: F-score distance threshold in normalised units (0.01).
    max_extent: a prediction with a vertex farther than this (normalised units, i.e. times the
        ground truth's bounding-box diagonal) from the ground truth's centre is failed as absurd.
    max_faces: predictions with more faces are failed (guards memory and time).
    """

    n_points: int = 2048
    seed: int = 0
    fscore_tau: float = 0.01
    max_extent: float = 10.0
    max_faces: int = 5_000_000

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class MetricResult:
    """Scores of one prediction; ``ok=False`` carries ``failure`` and NaN scores."""

    ok: bool
    emd: float = float("nan")
    chamfer_l2: float = float("nan")
    chamfer_l1: float = float("nan")
    fscore: float = float("nan")
    precision: float = float("nan")
    recall: float = float("nan")
    failure: str | None = None

    def to_dict(self) -> dict:
        return asdict(self)


def sample_surface(mesh: trimesh.Trimesh, n: int, seed: int | np.random.SeedSequence) -> np.ndarray:
    """Sample ``n`` points uniformly over the surface area of ``mesh``; returns (n, 3) float64.

    Faces are drawn with probability proportional to area, then a uniform barycentric point
    inside each drawn face (square-root trick). Same seed and mesh give identical points.
    """
    rng = np.random.default_rng(seed)
    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int64)
    tri = v[f]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    total = area.sum()
    if not np.isfinite(total) or total <= 0:
        raise ValueError("mesh has no surface area to sample")
    cdf = np.cumsum(area) / total
    idx = np.searchsorted(cdf, rng.random(n), side="right")
    idx = np.minimum(idx, len(f) - 1)
    r1 = np.sqrt(rng.random(n))[:, None]
    r2 = rng.random(n)[:, None]
    t = tri[idx]
    return (1 - r1) * t[:, 0] + r1 * (1 - r2) * t[:, 1] + r1 * r2 * t[:, 2]


def emd(a: np.ndarray, b: np.ndarray) -> float:
    """Exact earth mover's distance between equal-size point sets (N, 3): mean matched distance.

    Euclidean cost matrix, optimal one-to-one assignment (``linear_sum_assignment``, warm-started
    by auction prices; see :mod:`tactbench.eval.assignment`).
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 2:
        raise ValueError(f"EMD needs two point sets of equal shape (N, D), got {a.shape} "
                         f"and {b.shape}")
    cost = cdist(a, b)
    rows, cols = exact_assignment(cost)
    return float(cost[rows, cols].mean())


def nearest_distances(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest-neighbour distances: ``a`` to ``b`` (N,) and ``b`` to ``a`` (M,)."""
    d_ab = cKDTree(b).query(a, k=1)[0]
    d_ba = cKDTree(a).query(b, k=1)[0]
    return d_ab, d_ba


def chamfer(a: np.ndarray, b: np.ndarray, squared: bool = True) -> float:
    """Chamfer distance between point sets (N, 3) and (M, 3).

    ``squared=True``: mean(d_ab^2) + mean(d_ba^2) (pytorch3d default, TouchSDF's number).
    ``squared=False``: (mean(d_ab) + mean(d_ba)) / 2 (the unsquared "L1" form of PCN-style papers).
    """
    d_ab, d_ba = nearest_distances(a, b)
    return _chamfer_from(d_ab, d_ba, squared)


def _chamfer_from(d_ab: np.ndarray, d_ba: np.ndarray, squared: bool) -> float:
    if squared:
        return float(np.mean(d_ab**2) + np.mean(d_ba**2))
    return float(0.5 * (np.mean(d_ab) + np.mean(d_ba)))


def fscore(pred: np.ndarray, gt: np.ndarray, tau: float = 0.01) -> tuple[float, float, float]:
    """F-score at threshold ``tau``: returns (F, precision, recall).

    precision = fraction of predicted points within ``tau`` of the ground truth, recall = fraction
    of ground-truth points within ``tau`` of the prediction, F = 2PR / (P + R) (0 when both are 0).
    """
    d_pg, d_gp = nearest_distances(pred, gt)
    return _fscore_from(d_pg, d_gp, tau)


def _fscore_from(d_pg: np.ndarray, d_gp: np.ndarray, tau: float) -> tuple[float, float, float]:
    p = float(np.mean(d_pg < tau))
    r = float(np.mean(d_gp < tau))
    f = 0.0 if p + r == 0 else 2 * p * r / (p + r)
    return f, p, r


def normalisation(gt_world: trimesh.Trimesh) -> tuple[np.ndarray, float]:
    """Centre (3,) and scale (bbox diagonal, metres) of the ground truth's normalised frame."""
    v = np.asarray(gt_world.vertices, dtype=np.float64)
    lo, hi = v.min(axis=0), v.max(axis=0)
    return (lo + hi) / 2, float(np.linalg.norm(hi - lo))


def to_normalised(mesh: trimesh.Trimesh, centre: np.ndarray, scale: float) -> trimesh.Trimesh:
    """Copy of ``mesh`` mapped by ``(x - centre) / scale``."""
    v = (np.asarray(mesh.vertices, dtype=np.float64) - centre) / scale
    return trimesh.Trimesh(v, np.asarray(mesh.faces), process=False)


def check_prediction(
    mesh: object, centre: np.ndarray, scale: float, config: MetricConfig
) -> str | None:
    """Why ``mesh`` cannot be scored (one line), or None when it can."""
    if mesh is None:
        return "no mesh was returned"
    if not isinstance(mesh, trimesh.Trimesh):
        return f"expected a trimesh.Trimesh, got {type(mesh).__name__}"
    v = np.asarray(mesh.vertices)
    f = np.asarray(mesh.faces)
    if len(v) == 0 or len(f) == 0:
        return f"mesh is empty ({len(v)} vertices, {len(f)} faces)"
    if len(f) > config.max_faces:
        return f"mesh has {len(f)} faces (limit {config.max_faces})"
    if f.min() < 0 or f.max() >= len(v):
        return "mesh faces index vertices that do not exist"
    used = v[np.unique(f)]
    if not np.all(np.isfinite(used)):
        return "mesh has non-finite vertex coordinates"
    reach = float(np.max(np.linalg.norm((used - centre) / scale, axis=1)))
    if reach > config.max_extent:
        return (
            f"mesh is absurdly large: a vertex lies {reach:.3g} normalised units from the "
            f"ground-truth centre (limit {config.max_extent:g})"
        )
    tri = v[f]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    if not area.sum() > 0:
        return "mesh has zero surface area"
    return None


def evaluate_points(pred: np.ndarray, gt: np.ndarray, tau: float = 0.01) -> MetricResult:
    """All metrics between sampled point sets (normalised frame), pred (N, 3) vs gt (N, 3)."""
    d_pg, d_gp = nearest_distances(pred, gt)
    f, p, r = _fscore_from(d_pg, d_gp, tau)
    return MetricResult(
        ok=True,
        emd=emd(pred, gt),
        chamfer_l2=_chamfer_from(d_pg, d_gp, True),
        chamfer_l1=_chamfer_from(d_pg, d_gp, False),
        fscore=f,
        precision=p,
        recall=r,
    )


def evaluate_mesh(
    pred_world: trimesh.Trimesh | None,
    gt_world: trimesh.Trimesh,
    config: MetricConfig | None = None,
) -> MetricResult:
    """Score a predicted mesh (world frame, metres) against the ground truth (world frame).

    Both are mapped into the ground truth's normalised frame (:func:`normalisation`), sampled with
    ``config.n_points`` points each and compared. Unscorable predictions give ``ok=False``.
    """
    config = config or MetricConfig()
    centre, scale = normalisation(gt_world)
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError("ground-truth mesh has a degenerate bounding box")
    reason = check_prediction(pred_world, centre, scale, config)
    if reason is not None:
        return MetricResult(ok=False, failure=reason)
    gt_seed, pred_seed = np.random.SeedSequence(config.seed).spawn(2)
    gt_pts = sample_surface(to_normalised(gt_world, centre, scale), config.n_points, gt_seed)
    pred_pts = sample_surface(to_normalised(pred_world, centre, scale), config.n_points, pred_seed)
    return evaluate_points(pred_pts, gt_pts, config.fscore_tau)


def touch_surface_error(mesh: trimesh.Trimesh, points: np.ndarray, normals: np.ndarray
                        ) -> tuple[float, float]:
    """How well ``mesh`` meets the touched surface: the median distance (the points' unit) from
    the true contact ``points`` (N, 3) to the mesh, and the median angle (degrees) between their
    unit outward ``normals`` (N, 3) and the normal of the mesh face closest to each. NaN for
    no points or an empty mesh."""
    import open3d as o3d

    if len(points) == 0 or len(mesh.faces) == 0:
        return float("nan"), float("nan")
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.asarray(mesh.vertices, dtype=np.float32)),
                        o3d.core.Tensor(np.asarray(mesh.faces, dtype=np.uint32)))
    near = scene.compute_closest_points(o3d.core.Tensor(np.asarray(points, dtype=np.float32)))
    dist = np.linalg.norm(near["points"].numpy() - points, axis=1)
    cos = np.sum(near["primitive_normals"].numpy() * normals, axis=1)
    angle = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    return float(np.median(dist)), float(np.median(angle))
