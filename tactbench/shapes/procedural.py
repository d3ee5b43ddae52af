"""Seeded procedural shapes: six benchmark categories, six extra prior ones and four open-world.

``make_shape(category, seed)`` draws a frozen parameter set from the seed, builds the solid in
centimetres with ``trimesh.creation`` primitives and manifold3d booleans, and returns it in the
normalised frame (bounding-box centre at the origin, bounding-box diagonal 1). Vessels stand
along +y; the camera's lens points along +z; the guitar's neck points along +y, its top faces +z.

``EXTRA_CATEGORIES`` (airplane, can, cup, lamp, tin, vase) are never used by the benchmark;
they only widen the corpus the 2D normal-map prior is trained on (``PRIOR_CATEGORIES``).
Cans, cups, lamps, tins and vases stand along +y; an airplane's nose points along +z, its
wings span x and its fin points up along +y.

``OPEN_CATEGORIES`` (teapot, bucket, wineglass, hammer) appear only in the ``open-v1`` set:
no learned model trains on them (``open_world.py``).
"""

from __future__ import annotations

import zlib
from collections.abc import Callable
from typing import Any

import numpy as np
import trimesh

from tactbench.errors import TactbenchError
from tactbench.shapes import (
    aircraft,
    camera,
    containers,
    cups,
    guitar,
    hollowware,
    lamp,
    open_vessels,
    open_world,
    vessels,
)
from tactbench.shapes.normalize import normalize_mesh

CATEGORIES: tuple[str, ...] = ("bottle", "bowl", "camera", "guitar", "jar", "mug")
EXTRA_CATEGORIES: tuple[str, ...] = ("airplane", "can", "cup", "lamp", "tin", "vase")
PRIOR_CATEGORIES: tuple[str, ...] = CATEGORIES + EXTRA_CATEGORIES
# open-world categories: in the open-v1 set only, never in any training data (open_world.py)
OPEN_CATEGORIES: tuple[str, ...] = ("teapot", "bucket", "wineglass", "hammer")
ALL_CATEGORIES: tuple[str, ...] = PRIOR_CATEGORIES + OPEN_CATEGORIES
PROMPTS: dict[str, str] = {c: f"a {c}" for c in CATEGORIES}
PRIOR_PROMPTS: dict[str, str] = {
    c: f"{'an' if c[0] in 'aeiou' else 'a'} {c}" for c in PRIOR_CATEGORIES
}
OPEN_PROMPTS: dict[str, str] = {"teapot": "a teapot", "bucket": "a bucket",
                                "wineglass": "a wine glass", "hammer": "a hammer"}

_REGISTRY: dict[str, tuple[Callable[[np.random.Generator, int], Any], Callable, Callable]] = {
    "bottle": (vessels.sample_bottle, vessels.build_bottle, vessels.describe_bottle),
    "bowl": (open_vessels.sample_bowl, open_vessels.build_bowl, open_vessels.describe_bowl),
    "camera": (camera.sample_camera, camera.build_camera, camera.describe_camera),
    "guitar": (guitar.sample_guitar, guitar.build_guitar, guitar.describe_guitar),
    "jar": (vessels.sample_jar, vessels.build_jar, vessels.describe_jar),
    "mug": (open_vessels.sample_mug, open_vessels.build_mug, open_vessels.describe_mug),
    # extra categories for the prior only
    "airplane": (aircraft.sample_airplane, aircraft.build_airplane, aircraft.describe_airplane),
    "can": (containers.sample_can, containers.build_can, containers.describe_can),
    "cup": (cups.sample_cup, cups.build_cup, cups.describe_cup),
    "lamp": (lamp.sample_lamp, lamp.build_lamp, lamp.describe_lamp),
    "tin": (containers.sample_tin, containers.build_tin, containers.describe_tin),
    "vase": (hollowware.sample_vase, hollowware.build_vase, hollowware.describe_vase),
    # open-world categories (open-v1 only)
    "teapot": (open_world.sample_teapot, open_world.build_teapot, open_world.describe_teapot),
    "bucket": (open_world.sample_bucket, open_world.build_bucket, open_world.describe_bucket),
    "wineglass": (open_world.sample_glass, open_world.build_glass, open_world.describe_glass),
    "hammer": (open_world.sample_hammer, open_world.build_hammer, open_world.describe_hammer),
}


def _check(category: str, seed: int) -> None:
    if category not in _REGISTRY:
        raise TactbenchError(
            f"unknown shape category '{category}'; choose one of {', '.join(ALL_CATEGORIES)}"
        )
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise TactbenchError(f"shape seed must be a non-negative integer, got {seed!r}")


def rng_for(category: str, seed: int) -> np.random.Generator:
    """The generator behind ``sample_params``: seeded by (seed, crc32 of the category)."""
    _check(category, seed)
    return np.random.default_rng([int(seed), zlib.crc32(category.encode("ascii"))])


def sample_params(category: str, seed: int) -> Any:
    """Frozen parameter dataclass of ``category`` drawn from ``seed`` (same seed, same params).

    The main style of each category (shoulder, wall family, camera type, guitar type, lid,
    handle shape; airplane, can, cup, lamp, tin and vase type) cycles with ``seed`` so that any
    run of consecutive seeds covers all styles.
    """
    rng = rng_for(category, seed)
    return _REGISTRY[category][0](rng, int(seed))


def build_raw(category: str, params: Any) -> trimesh.Trimesh:
    """Build the un-normalised solid (centimetres) of ``category`` from its params."""
    _check(category, 0)
    return _REGISTRY[category][1](params)


def make_shape(category: str, seed: int) -> trimesh.Trimesh:
    """Watertight, single-body mesh of ``category`` from ``seed``, in the normalised frame."""
    mesh = build_raw(category, sample_params(category, seed))
    mesh.merge_vertices()
    if mesh.volume < 0:
        mesh.invert()
    return normalize_mesh(mesh)[0]


def describe(category: str, seed: int) -> str:
    """Short English caption of the shape ``make_shape(category, seed)`` returns."""
    params = sample_params(category, seed)
    return _REGISTRY[category][2](params)
