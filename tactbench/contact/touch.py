"""Simulated touches of one object: candidates -> poses -> pressed height, depth and normal maps.

Per candidate p (Poisson-disk surface point, face normal n_p; object centre c):
  a. approach a: radial (p - c)/|p - c| or n_p (``ContactConfig.approach``); the sensor starts
     ``standoff`` out along a and moves along -a to the first surface point q;
  b. perceive: a sparse bundle of rays parallel to -a over the sensor area gives the robust mean
     outward normal n of the visible surface near q;
  c. align: sensor +z = -n, x = world +x (or +y) made perpendicular, y = z x x;
  d. press: the pixel grid cast along +z (every 4th pixel, then the window that can touch the
     gel); the gel is placed so the deepest object point indents it by exactly the press
     depth; the pose origin is the undeformed gel centre;
  e. virtual camera: perspective rays from ``camera_offset`` behind the gel give z-depth and
     sensor-frame normals where the object penetrates the gel.
Rejection reasons (counted in ``Contacts.rejected``): "occluded" (no usable approach),
"perceive" (too few normals seen), "collision" (the pressing slab starts inside a closed
object), "small_contact" (contact below ``min_contact_fraction`` of the pixels).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
import trimesh

from tactbench.contact.config import ContactConfig
from tactbench.contact.poses import (
    Approach,
    choose_approaches,
    frame_from_z,
    perceive_normal,
)
from tactbench.contact.press import Press, SensorRays, press_touch, sensor_rays, virtual_camera
from tactbench.contact.raycast import Scene
from tactbench.contact.sampling import farthest_point_order, poisson_disk_candidates
from tactbench.errors import TactbenchError
from tactbench.sensor.presets import SensorSpec

REASONS = ("occluded", "perceive", "collision", "small_contact")


@dataclass(frozen=True)
class Contacts:
    """K simulated touches of one object, stacked, in farthest-point order of contact points.

    Attributes:
        pose: (K, 4, 4) float64 world_T_sensor (origin: centre of the undeformed gel surface).
        height: (K, H, W) float32 orthographic object indentation into the gel, metres.
        mask: (K, H, W) bool orthographic contact mask, height > mask_threshold.
        depth: (K, H, W) float32 virtual-camera z-depth, metres, 0 = no contact. Its
            ``depth > 0`` region is the perspective view of the same contact (same rule:
            penetration > mask_threshold): pixel (r, c) sees the surface point at
            (1 - indentation / camera_offset) times that pixel's gel-plane position. Where the
            indentation fades out smoothly (curved surfaces) both masks agree to a pixel; at a
            step (an edge of the object inside the footprint, or a domed gel) the perspective
            region is larger by up to press_depth / camera_offset (5 % at 1 mm) in size.
        normal: (K, H, W, 3) float32 outward unit surface normals in the sensor frame
            (facing the camera, so z < 0; the mesh's flat face normals), zeros where
            depth == 0.
        press_depth: (K,) float32 achieved press depth (== max of each height map).
        contact_area: (K,) float32 mask pixels x pixel_size^2, m^2.
        contact_point: (K, 3) float64 world surface point of each touch (see ``Press``).
        approach: (K,) int8, 0 = radial, 1 = normal approach.
        candidate: (K,) int64 index of the Poisson-disk candidate of each touch.
        n_candidates: candidates sampled; n_evaluated: candidates tried (greedy selection stops
            early); n_valid: valid touches found; n_rejected: evaluated but invalid.
        rejected: rejections per reason ("occluded", "perceive", "collision", "small_contact").
    """

    pose: np.ndarray
    height: np.ndarray
    mask: np.ndarray
    depth: np.ndarray
    normal: np.ndarray
    press_depth: np.ndarray
    contact_area: np.ndarray
    contact_point: np.ndarray
    approach: np.ndarray
    candidate: np.ndarray
    n_candidates: int
    n_evaluated: int
    n_valid: int
    n_rejected: int
    rejected: dict[str, int] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.pose)


@dataclass(frozen=True)
class Touch:
    """A valid candidate: its approach, sensor orientation and pressed result."""

    candidate: int
    approach: Approach
    rotation: np.ndarray
    depth: float
    press: Press


def evaluate_candidate(
    scene: Scene,
    rays: SensorRays,
    approach: Approach | None,
    depth: float,
    sensor: SensorSpec,
    config: ContactConfig,
    candidate: int = -1,
) -> Touch | str:
    """Perceive, align and press one candidate; a :class:`Touch` or the rejection reason."""
    if approach is None:
        return "occluded"
    normal = perceive_normal(scene, approach, sensor, config)
    if normal is None:
        return "perceive"
    rotation = frame_from_z(-normal)
    pressed = press_touch(scene, rays, approach.hit, rotation, depth, sensor, config)
    if isinstance(pressed, str):
        return pressed
    return Touch(candidate, approach, rotation, depth, pressed)


def _start_index(points: np.ndarray) -> int:
    """Farthest-point seed: the point farthest from the mean (ties: lowest index)."""
    return int(np.argmax(np.sum((points - points.mean(axis=0)) ** 2, axis=1)))


@dataclass(frozen=True)
class CandidateSet:
    """The Poisson-disk candidates of one object and how each would be touched.

    Attributes:
        points, normals: (N, 3) float64 world surface points and their face normals.
        depths: (N,) float64 press depth of each candidate, metres.
        approaches: N approaches (None: occluded, see ``choose_approaches``).
        order: (N,) int64 the farthest-point order in which ``generate`` tries them.
    """

    points: np.ndarray
    normals: np.ndarray
    depths: np.ndarray
    approaches: list[Approach | None]
    order: np.ndarray


def candidate_set(scene: Scene, mesh: trimesh.Trimesh, centre: np.ndarray,
                  config: ContactConfig, seed: int) -> CandidateSet:
    """``config.candidates`` Poisson-disk candidates of ``mesh`` (world frame), their press
    depths (seeded by ``seed``), approaches and farthest-point order."""
    n_cand = config.candidates
    points, normals = poisson_disk_candidates(mesh, n_cand, seed)
    if config.press_depth_range is not None:
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), 1]))
        depths = rng.uniform(*config.press_depth_range, size=n_cand)
    else:
        depths = np.full(n_cand, config.press_depth)
    approaches = choose_approaches(scene, points, normals, centre, config)
    order = farthest_point_order(points, _start_index(points))
    return CandidateSet(points, normals, depths, approaches, order)


def simulate_contacts(
    mesh: trimesh.Trimesh,
    centre: np.ndarray,
    sensor: SensorSpec,
    config: ContactConfig,
    seed: int,
    progress: Callable[[int, int], None] | None = None,
) -> Contacts:
    """Simulate up to ``config.stored_touches`` touches of ``mesh`` (world frame, metres).

    ``centre`` (3,) is the object centre for the radial approach (the mesh's bbox centre).
    Candidates are Poisson-disk samples (``config.candidates`` of them), tried in farthest-point
    order; see :class:`ContactConfig` for the rules. Fewer valid touches than asked -> all of
    them (check ``len(result)``). ``progress(done, total)`` is called after every candidate tried
    (total = number of candidates) and once at the end with done == total.
    """
    centre = np.asarray(centre, dtype=np.float64).reshape(-1)
    if centre.shape != (3,) or not np.isfinite(centre).all():
        raise TactbenchError(f"object centre must be 3 finite numbers, got {centre!r}")
    scene = Scene(mesh)
    rays = sensor_rays(sensor, config)
    n_cand = config.candidates
    cands = candidate_set(scene, mesh, centre, config, seed)
    target = config.stored_touches
    greedy = config.selection == "greedy"
    rejected = dict.fromkeys(REASONS, 0)
    valid: list[Touch] = []
    evaluated = 0
    for i in cands.order:
        if greedy and len(valid) >= target:
            break
        result = evaluate_candidate(scene, rays, cands.approaches[i], float(cands.depths[i]),
                                    sensor, config, int(i))
        evaluated += 1
        if isinstance(result, str):
            rejected[result] += 1
        elif greedy:
            valid.append(result)
        else:  # keep memory flat: the maps of the chosen touches are pressed again below
            valid.append(replace(result, press=replace(result.press, height=None, mask=None)))
        if progress is not None:
            progress(evaluated, n_cand)
    if valid:
        cps = np.stack([t.press.contact_point for t in valid])
        keep = farthest_point_order(cps, _start_index(cps))[:target]
        # Re-order the kept set from its own seed so that the stored order is itself an FPS order.
        sub = cps[keep]
        keep = keep[farthest_point_order(sub, _start_index(sub))]
    else:
        keep = np.zeros(0, dtype=np.int64)
    chosen = [valid[k] for k in keep]
    contacts = stack_touches(scene, rays, chosen, sensor, config)
    if progress is not None:
        progress(n_cand, n_cand)
    return Contacts(
        **contacts,
        n_candidates=n_cand,
        n_evaluated=evaluated,
        n_valid=len(valid),
        n_rejected=evaluated - len(valid),
        rejected=rejected,
    )


def simulate_touch(
    mesh: trimesh.Trimesh | Scene,
    point: np.ndarray,
    normal: np.ndarray,
    centre: np.ndarray,
    sensor: SensorSpec,
    config: ContactConfig,
    press_depth: float | None = None,
) -> Contacts:
    """One touch at the candidate ``point`` (3,) with face normal ``normal`` (3,).

    The same pipeline as :func:`simulate_contacts` for a single, given candidate; the result
    holds 1 touch, or 0 with the rejection reason counted. ``press_depth`` defaults to
    ``config.press_depth``.
    """
    scene = mesh if isinstance(mesh, Scene) else Scene(mesh)
    rays = sensor_rays(sensor, config)
    point = np.asarray(point, dtype=np.float64).reshape(1, 3)
    normal = np.asarray(normal, dtype=np.float64).reshape(1, 3)
    centre = np.asarray(centre, dtype=np.float64).reshape(3)
    depth = config.press_depth if press_depth is None else float(press_depth)
    approach = choose_approaches(scene, point, normal, centre, config)[0]
    result = evaluate_candidate(scene, rays, approach, depth, sensor, config, 0)
    rejected = dict.fromkeys(REASONS, 0)
    touches = []
    if isinstance(result, str):
        rejected[result] += 1
    else:
        touches.append(result)
    return Contacts(
        **stack_touches(scene, rays, touches, sensor, config),
        n_candidates=1,
        n_evaluated=1,
        n_valid=len(touches),
        n_rejected=1 - len(touches),
        rejected=rejected,
    )


def stack_touches(
    scene: Scene, rays: SensorRays, touches: list[Touch], sensor: SensorSpec,
    config: ContactConfig,
) -> dict[str, np.ndarray]:
    """The :class:`Contacts` arrays of ``touches`` (pressed again where their maps were
    dropped), with their virtual-camera depth and normal maps."""
    k, h, w = len(touches), sensor.rows, sensor.cols
    out = {
        "pose": np.zeros((k, 4, 4)),
        "height": np.zeros((k, h, w), np.float32),
        "mask": np.zeros((k, h, w), bool),
        "depth": np.zeros((k, h, w), np.float32),
        "normal": np.zeros((k, h, w, 3), np.float32),
        "press_depth": np.zeros(k, np.float32),
        "contact_area": np.zeros(k, np.float32),
        "contact_point": np.zeros((k, 3)),
        "approach": np.zeros(k, np.int8),
        "candidate": np.zeros(k, np.int64),
    }
    for j, t in enumerate(touches):
        p = t.press
        if p.height is None:
            p = press_touch(scene, rays, t.approach.hit, t.rotation, t.depth, sensor, config)
            if isinstance(p, str):  # cannot happen: pressing is deterministic
                raise RuntimeError(f"re-pressing candidate {t.candidate} gave {p!r}")
        depth, normal = virtual_camera(scene, rays, p, sensor, config)
        out["pose"][j] = p.pose
        out["height"][j] = p.height
        out["mask"][j] = p.mask
        out["depth"][j] = depth
        out["normal"][j] = normal
        out["press_depth"][j] = p.press_depth
        out["contact_area"][j] = p.mask.sum() * sensor.pixel_size**2
        out["contact_point"][j] = p.contact_point
        out["approach"][j] = t.approach.mode
        out["candidate"][j] = t.candidate
    return out
