"""Training renders of the embedded prior (``tactbench prior render``).

Normal maps of procedural shapes from the ``train`` seed range (never a benchmark seed), seen
exactly as stage 1 sees its field during guidance: the scene bound is built the way
``bound_from_points`` builds it from well-spread touches (bounding-box centre, 1.5 x the farthest
surface point, with a little jitter), cameras come from the same ``orbit_cameras`` (distance
2.5-3.0 bound radii, elevation -80..80, azimuth uniform, the field of view of ``object_fov``
in which the touched object fills the image from the nearest distance), and the
encoding is the stage-1 one (camera-frame OpenGL normals, ``rgb = (n + 1) / 2`` over white).
Open3D casts ``supersample^2`` rays per pixel, averaged (soft edges, like the NeuS opacity).

Each image keeps its category and the shape's detailed caption (``tactbench.shapes.describe``);
the training loop picks the class prompt, the caption or the empty prompt per sample.

Besides the twelve shape categories the set may hold ``HULL``: the convex hulls of the same
generators' shapes, captioned "a convex hull of a mug" (class prompt "a convex hull"), for
CFG's negative prompt (``guidance.negative``): a direction away from what the touches alone
make (stage 1 starts from the hull of the contact points) towards the class.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import open3d as o3d
import torch
import trimesh

from reconstruct.files import written_atomically
from reconstruct.render.rays import object_fov, orbit_cameras, pinhole_rays
from reconstruct.render.views import encode_nearness
from tactbench.errors import TactbenchError
from tactbench.shapes import PRIOR_CATEGORIES, PRIOR_PROMPTS, describe, make_shape, train_seeds

_GL = np.array([1.0, -1.0, -1.0])  # OpenCV camera axes -> OpenGL camera axes
HULL = "hull"
HULL_PROMPT = "a convex hull"
DATA_CATEGORIES = (*PRIOR_CATEGORIES, HULL)


def class_prompt(category: str) -> str:
    """The class prompt of a training category ("a mug"; ``HULL``: "a convex hull")."""
    return HULL_PROMPT if category == HULL else PRIOR_PROMPTS[category]


def hull_caption(category: str) -> str:
    """The caption of the convex hull of a ``category`` shape: "a convex hull of a mug"."""
    return f"{HULL_PROMPT} of {PRIOR_PROMPTS[category]}"


def parse_categories(text: str) -> tuple[str, ...]:
    """``--categories``: a comma list in which "all" stands for the twelve shape categories
    (e.g. "all,hull": those and the convex hulls)."""
    out: list[str] = []
    for c in (c.strip() for c in text.split(",")):
        out += PRIOR_CATEGORIES if c == "all" else [c]
    return tuple(out)


@dataclass(frozen=True)
class PriorDataConfig:
    """What ``tactbench prior render`` draws.

    categories: shape categories (default: the six benchmark ones and the six extra ones);
    shapes: shapes per category, the first seeds of ``train_seeds()`` (the ones TouchSDF is
    trained on); views: images per shape; resolution: image side (px); supersample: rays per
    pixel side; margin: bound radius / farthest surface point (stage 1: 1.5), jittered by
    ``margin_jitter`` (relative) and the centre by ``centre_jitter`` (bound radii); seed: camera
    draws; nearness: a fourth channel, the nearness map (``encode_nearness``).
    """

    categories: tuple[str, ...] = PRIOR_CATEGORIES
    shapes: int = 100
    views: int = 24
    resolution: int = 32
    supersample: int = 2
    margin: float = 1.5
    margin_jitter: float = 0.08
    centre_jitter: float = 0.03
    seed: int = 0
    nearness: bool = False

    def __post_init__(self) -> None:
        unknown = [c for c in self.categories if c not in DATA_CATEGORIES]
        if unknown:
            raise TactbenchError(f"unknown prior categories {', '.join(unknown)}; "
                                 f"choose from {', '.join(DATA_CATEGORIES)}")
        if min(self.shapes, self.views, self.resolution, self.supersample) < 1:
            raise TactbenchError("prior data: shapes, views, resolution and supersample must be "
                                 ">= 1")
        if self.shapes > len(train_seeds()):
            raise TactbenchError(f"prior data: at most {len(train_seeds())} train shapes per "
                                 f"category, got {self.shapes}")


@dataclass(frozen=True)
class _Bound:
    centre: np.ndarray
    radius: float


def stage1_like_bound(mesh: trimesh.Trimesh, rng: np.random.Generator, margin: float = 1.5,
                      margin_jitter: float = 0.0, centre_jitter: float = 0.0) -> _Bound:
    """The bound stage 1 would estimate from touches all over ``mesh`` (jittered)."""
    v = np.asarray(mesh.vertices, dtype=np.float64)
    centre = 0.5 * (v.min(0) + v.max(0))
    reach = float(np.linalg.norm(v - centre, axis=1).max())
    radius = margin * reach * (1.0 + margin_jitter * rng.uniform(-1.0, 1.0))
    return _Bound(centre + centre_jitter * radius * rng.uniform(-1.0, 1.0, 3), radius)


def render_normal_views(mesh: trimesh.Trimesh, cam_to_world: np.ndarray,
                        intrinsics: np.ndarray, size: int, supersample: int = 1,
                        bounds: list | None = None) -> np.ndarray:
    """(B, size, size, 3) float32 normal maps in [0, 1] of ``mesh`` (stage-1 encoding).

    cam_to_world (B, 4, 4) OpenCV; intrinsics (3, 3) for ``size``. Face normals, two-sided
    towards the camera; pixels average ``supersample^2`` rays. ``bounds``: each view's scene
    bound (``.centre``, ``.radius``); given, a fourth channel holds the nearness
    (``encode_nearness``, as stage 1 renders it): (B, size, size, 4).
    """
    cams = torch.as_tensor(np.asarray(cam_to_world), dtype=torch.float32)
    b, s = cams.shape[0], size * supersample
    k = torch.as_tensor(np.asarray(intrinsics), dtype=torch.float32).clone()
    k[:2] *= supersample
    rays = pinhole_rays(k, cams, s, s)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor.from_numpy(np.ascontiguousarray(mesh.vertices, dtype=np.float32)),
        o3d.core.Tensor.from_numpy(np.ascontiguousarray(mesh.faces, dtype=np.uint32)))
    r = np.concatenate([rays.origins.numpy(), rays.directions.numpy()], 1).astype(np.float32)
    hit = scene.cast_rays(o3d.core.Tensor.from_numpy(r))
    mask = np.isfinite(hit["t_hit"].numpy()).reshape(b, s * s)
    n = hit["primitive_normals"].numpy().astype(np.float64).reshape(b, s * s, 3)
    d = rays.directions.numpy().reshape(b, s * s, 3)
    n = np.where((np.sum(n * d, -1) > 0)[..., None], -n, n)
    rot = cams[:, :3, :3].numpy().astype(np.float64)
    n_cam = np.einsum("bji,bmj->bmi", rot, n) * _GL
    rgb = np.where(mask[..., None], 0.5 * (n_cam + 1.0), 1.0).reshape(b, s, s, 3)
    if bounds is not None:
        t = np.where(mask, hit["t_hit"].numpy().reshape(b, s * s), 0.0).reshape(b, s, s)
        near = encode_nearness(torch.as_tensor(t), torch.as_tensor(mask.reshape(b, s, s) * 1.0),
                               cams, np.stack([x.centre for x in bounds]),
                               [x.radius for x in bounds])
        rgb = np.concatenate([rgb, near.numpy().reshape(b, s, s, 1)], -1)
    c = rgb.shape[-1]
    rgb = rgb.reshape(b, size, supersample, size, supersample, c).mean(axis=(2, 4))
    return np.clip(rgb, 0.0, 1.0).astype(np.float32)


def render_shape_views(category: str, seed: int, config: PriorDataConfig,
                       rng: np.random.Generator, hull: bool = False) -> tuple[np.ndarray, str]:
    """(views, R, R, 3 or 4) uint8 renders of ``make_shape(category, seed)`` (``hull``: of its
    convex hull) and its caption."""
    mesh = make_shape(category, seed)
    mesh = mesh.convex_hull if hull else mesh
    g = torch.Generator().manual_seed(int(rng.integers(2**62)))
    cams, bounds = [], []
    for _ in range(config.views):  # one bound per view: the jitter varies within a shape
        bounds.append(stage1_like_bound(mesh, rng, config.margin, config.margin_jitter,
                                        config.centre_jitter))
        cam, k = orbit_cameras(bounds[-1], 1, g, size=config.resolution,
                               fov_deg=object_fov(config.margin))
        cams.append(cam.numpy()[0])
    images = render_normal_views(mesh, np.stack(cams), k.numpy(), config.resolution,
                                 config.supersample, bounds if config.nearness else None)
    caption = hull_caption(category) if hull else describe(category, seed)
    return np.round(images * 255).astype(np.uint8), caption


def _render_category(category: str, config: PriorDataConfig,
                     progress: Callable[[str], None] | None) -> dict[str, np.ndarray]:
    """The renders of one category; ``HULL``: shape i is the hull of seed i of the shape
    category i mod 12."""
    rng = np.random.default_rng([config.seed, DATA_CATEGORIES.index(category)])
    seeds = list(train_seeds()[: config.shapes])
    images, captions = [], []
    for i, seed in enumerate(seeds):
        if category == HULL:
            img, cap = render_shape_views(PRIOR_CATEGORIES[i % len(PRIOR_CATEGORIES)], seed,
                                          config, rng, hull=True)
        else:
            img, cap = render_shape_views(category, seed, config, rng)
        images.append(img)
        captions.append(cap)
        if progress is not None and (i + 1) % 10 == 0:
            progress(f"{category}: {i + 1}/{len(seeds)} shapes")
    return {"images": np.stack(images), "captions": np.array(captions),
            "seeds": np.array(seeds, dtype=np.int64)}


def render_training_set(config: PriorDataConfig, out: str | os.PathLike,
                        progress: Callable[[str], None] | None = None) -> Path:
    """Render every category into ``out`` (.npz); resumable, written atomically.

    Each category goes to ``<out>.parts/<category>.npz`` first (kept when interrupted, reused
    on rerun with the same settings); the merged file has images (N, S, V, R, R, 3) uint8
    (categories x shapes x views), captions (N, S), seeds (N, S), categories (N,) and the
    settings.
    """
    out = Path(out)
    parts = out.with_name(out.name + ".parts")
    parts.mkdir(parents=True, exist_ok=True)
    key = repr(dataclasses.replace(config, categories=()))  # what a part depends on
    merged: dict[str, list] = {"images": [], "captions": [], "seeds": []}
    for cat in config.categories:
        part = parts / f"{cat}.npz"
        if part.is_file():
            with np.load(part) as z:
                data = {k: z[k] for k in z.files} if str(z["key"]) == key else None
        else:
            data = None
        if data is None:
            data = _render_category(cat, config, progress)
            with written_atomically(part, ".npz") as tmp:
                np.savez(tmp, key=np.array(key), **data)
        elif progress is not None:
            progress(f"{cat}: reused {part}")
        for k in merged:
            merged[k].append(data[k])
    with written_atomically(out, ".npz") as tmp:
        np.savez(tmp, images=np.stack(merged["images"]), captions=np.stack(merged["captions"]),
                 seeds=np.stack(merged["seeds"]), categories=np.array(config.categories),
                 config=np.array(key))
    return out
