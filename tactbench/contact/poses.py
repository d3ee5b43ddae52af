"""Sensor orientation: approach directions, local-normal perception, sensor frames."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tactbench.contact.config import ContactConfig
from tactbench.contact.raycast import Scene
from tactbench.sensor.presets import SensorSpec
from tactbench.vec import dot, norm, rotate

RADIAL, NORMAL = 0, 1


def frame_from_z(z: np.ndarray) -> np.ndarray:
    """Right-handed rotation (3, 3) whose third column is the unit vector ``z``.

    x is world +x projected off z, or world +y when that is less parallel to z (ties: +x);
    y = z cross x. Deterministic and continuous away from the switch.
    """
    z = np.asarray(z, dtype=np.float64)
    z = z / norm(z)
    ref = np.array([1.0, 0.0, 0.0]) if abs(z[0]) <= abs(z[1]) else np.array([0.0, 1.0, 0.0])
    x = ref - dot(ref, z) * z
    x /= norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=1)


def unit_rows(v: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Rows of ``v`` normalised; rows shorter than 1e-12 are replaced by ``fallback`` rows."""
    v = np.asarray(v, dtype=np.float64)
    length = norm(v)[:, None]
    ok = length[:, 0] > 1e-12
    out = np.array(fallback, dtype=np.float64, copy=True)
    out[ok] = v[ok] / length[ok]
    return out


def _refine(normals: np.ndarray, mean: np.ndarray, cos_limit: float, iterations: int
            ) -> np.ndarray | None:
    for _ in range(iterations + 1):
        length = norm(mean)
        if length < 1e-9:
            return None
        mean = mean / length
        keep = dot(normals, mean) >= cos_limit
        if not keep.any():
            return None
        mean = normals[keep].mean(axis=0)
    length = norm(mean)
    return None if length < 1e-9 else mean / length


def robust_mean_normal(
    normals: np.ndarray, max_angle_deg: float = 45.0, iterations: int = 2
) -> np.ndarray | None:
    """Unit mean of ``normals`` (N, 3) after discarding those > ``max_angle_deg`` from the mean.

    The mean is re-estimated ``iterations`` times from the kept normals. When the plain mean
    has no normal within the angle (e.g. a box corner: three perpendicular faces), the start
    is instead the normal with the most others within the angle (the dominant face). None when
    nothing is left or the normals cancel out.
    """
    normals = np.asarray(normals, dtype=np.float64)
    if len(normals) == 0:
        return None
    cos_limit = float(np.cos(np.radians(max_angle_deg)))
    mean = _refine(normals, normals.mean(axis=0), cos_limit, iterations)
    if mean is None:
        sub = normals[:: max(1, len(normals) // 256)]
        counts = (dot(sub[:, None], sub[None]) >= cos_limit).sum(axis=1)
        mean = _refine(normals, sub[int(np.argmax(counts))], cos_limit, iterations)
    return mean


def grid_offsets(rows: int, cols: int, width: float, height: float) -> np.ndarray:
    """(rows * cols, 2) cell-centre (x, y) offsets of a rows x cols grid over width x height.

    Row-major; x along columns, y along rows, centred on 0 (the sensor pixel convention).
    """
    x = (np.arange(cols) + 0.5 - cols / 2.0) * (width / cols)
    y = (np.arange(rows) + 0.5 - rows / 2.0) * (height / rows)
    gx, gy = np.meshgrid(x, y)
    return np.stack([gx.ravel(), gy.ravel()], axis=1)


@dataclass(frozen=True)
class Approach:
    """Where the sensor meets the object first.

    Attributes:
        direction: (3,) unit approach vector a (object -> sensor start).
        start: (3,) sensor start point, ``standoff`` out along a from the candidate.
        hit: (3,) first surface point along -a from the start.
        mode: RADIAL or NORMAL.
    """

    direction: np.ndarray
    start: np.ndarray
    hit: np.ndarray
    mode: int


def approach_directions(
    points: np.ndarray, normals: np.ndarray, centre: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Radial (p - centre, unit; the face normal where p == centre) and normal directions."""
    normals = unit_rows(normals, np.tile([0.0, 0.0, 1.0], (len(normals), 1)))
    radial = unit_rows(np.asarray(points) - np.asarray(centre)[None, :], normals)
    return radial, normals


def choose_approaches(
    scene: Scene, points: np.ndarray, normals: np.ndarray, centre: np.ndarray,
    config: ContactConfig,
) -> list[Approach | None]:
    """Approach of each candidate by ``config.approach`` (one batched cast); None = occluded.

    A try is usable when the first hit along -a from the start is surface (for a closed mesh:
    not a back face, i.e. the start is outside the object). "radial" and "normal" accept the
    hit wherever it lands; "radial-then-normal" needs it within ``approach_tolerance`` of the
    candidate, trying radial first, then normal.
    """
    points = np.asarray(points, dtype=np.float64)
    radial, normal = approach_directions(points, normals, centre)
    tries = {"radial": [radial], "normal": [normal], "radial-then-normal": [radial, normal]}
    dirs = tries[config.approach]
    modes = [RADIAL, NORMAL] if config.approach != "normal" else [NORMAL]
    starts = [points + config.standoff * d for d in dirs]
    hits = scene.cast(np.concatenate(starts), -np.concatenate(dirs))
    n = len(points)
    strict = config.approach == "radial-then-normal"
    out: list[Approach | None] = [None] * n
    for k, (d, s) in enumerate(zip(dirs, starts, strict=True)):
        sl = slice(k * n, (k + 1) * n)
        t, surface = hits.t[sl], hits.surface[sl]
        hit_points = s - np.where(np.isfinite(t), t, 0.0)[:, None] * d
        near = norm(hit_points - points) <= config.approach_tolerance
        ok = surface & (near if strict else True)
        for i in np.flatnonzero(ok):
            if out[i] is None:
                out[i] = Approach(d[i].copy(), s[i].copy(), hit_points[i].copy(), modes[k])
    return out


def perceive_normal(
    scene: Scene, approach: Approach, sensor: SensorSpec, config: ContactConfig
) -> np.ndarray | None:
    """Robust mean outward normal of the surface in the sensor's field of view, or None.

    A ``perceive_grid`` bundle of rays parallel to -a over ``normal_fov_fraction`` of the
    sensor area, from the start point; hits within ``perceive_window`` of the nearest hit are
    kept; needs ``min_perceive_hits`` of them.
    """
    frame = frame_from_z(-approach.direction)
    rows, cols = config.perceive_grid
    f = config.normal_fov_fraction
    offsets = grid_offsets(rows, cols, f * sensor.width, f * sensor.height)
    origins = approach.start + rotate(np.column_stack([offsets, np.zeros(len(offsets))]), frame)
    hits = scene.cast(origins, -approach.direction)
    if not hits.surface.any():
        return None
    t = np.where(hits.surface, hits.t, np.inf)
    keep = t <= t.min() + config.perceive_window
    if keep.sum() < config.min_perceive_hits:
        return None
    return robust_mean_normal(hits.normal[keep], config.perceive_max_angle)
