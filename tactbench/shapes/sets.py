"""Named object sets, the ``--shapes`` argument resolver and mesh loading for any object.

Named sets are fixed forever: ``ci`` is seed 0 of each category (6 objects), ``bench-v1``
seeds 0..9 of each category (60 objects). Learned priors train on ``train_seeds()``
(10000..19999), which never overlap benchmark seeds. ``open-v1`` (24 objects) holds what no
learned model here trains on: seeds 0..2 of the four open-world categories and the twelve real
meshes of ``assets/meshes/manifest.csv`` (with their up axes); ``ci-open`` is four of them,
for the CI regression.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import trimesh

from tactbench.assets import assets_dir
from tactbench.errors import TactbenchError, short_reason
from tactbench.shapes.files import (
    MANIFEST_SUFFIXES,
    specs_from_file,
    specs_from_folder,
    specs_from_manifest,
)
from tactbench.shapes.normalize import normalize_mesh, turn_up, validate_mesh
from tactbench.shapes.procedural import ALL_CATEGORIES, CATEGORIES, OPEN_CATEGORIES, make_shape
from tactbench.shapes.specs import PROCEDURAL, ObjectSpec, procedural_spec

TRAIN_SEED_START = 10000
TRAIN_SEED_STOP = 20000
OBJECT_SETS: tuple[str, ...] = ("ci", "bench-v1", "open-v1", "ci-open")
_SEEDS = {"ci": 1, "bench-v1": 10, "open-v1": 3}  # seeds 0..n-1 of each category
CI_OPEN = ("teapot-0000", "hammer-0000", "bunny", "duck")
DEFAULT_PER_CATEGORY = 10


def open_meshes_manifest() -> Path:
    """The manifest of the real meshes of ``open-v1`` (``assets/meshes/manifest.csv``)."""
    return assets_dir() / "meshes" / "manifest.csv"


def train_seeds() -> range:
    """Seeds reserved for training learned priors and baselines (never benchmarked)."""
    return range(TRAIN_SEED_START, TRAIN_SEED_STOP)


def _procedural(categories: list[str], n: int, first_seed: int = 0) -> list[ObjectSpec]:
    return [procedural_spec(c, s) for c in categories for s in range(first_seed, first_seed + n)]


def object_set(name: str) -> list[ObjectSpec]:
    """The named object set ``name`` (one of ``OBJECT_SETS``): procedural objects ordered by
    category then seed, then (open sets) the real meshes in manifest order."""
    if name not in OBJECT_SETS:
        raise TactbenchError(f"unknown object set '{name}'; choose one of {', '.join(OBJECT_SETS)}")
    if name in ("ci", "bench-v1"):
        return _procedural(list(CATEGORIES), _SEEDS[name])
    specs = _procedural(list(OPEN_CATEGORIES), _SEEDS["open-v1"])
    specs += specs_from_manifest(open_meshes_manifest())
    return specs if name == "open-v1" else [s for s in specs if s.object_id in CI_OPEN]


def _truncate(specs: list[ObjectSpec], per_category: int | None) -> list[ObjectSpec]:
    if per_category is None:
        return specs
    counts: dict[str, int] = {}
    out = []
    for spec in specs:
        counts[spec.category] = counts.get(spec.category, 0) + 1
        if counts[spec.category] <= per_category:
            out.append(spec)
    return out


def resolve_shapes(arg: str, per_category: int | None = None,
                   first_seed: int = 0, up: str | None = None) -> list[ObjectSpec]:
    """Objects named by a ``--shapes`` argument.

    ``arg`` is a named set (``OBJECT_SETS``), a comma list of categories ("bottle,mug":
    seeds ``first_seed`` .. ``first_seed`` + N - 1 each, N = ``per_category`` or 10; any of
    the sixteen categories), a folder of meshes, a mesh file, or a .csv / .json manifest.
    ``per_category`` keeps at most that many objects per category (for named sets, folders
    and manifests). ``up`` (``--up-axis``) is the mesh files' axis that points up (a
    manifest's ``up`` column wins); named sets and procedural objects fix their own.
    """
    if per_category is not None and (
        isinstance(per_category, bool)
        or not isinstance(per_category, int | np.integer)
        or per_category < 1
    ):
        raise TactbenchError(
            f"objects per category must be a positive integer, got {per_category!r}"
        )
    arg = str(arg).strip()
    if not arg:
        raise TactbenchError(
            f"no shapes given; use a named set ({', '.join(OBJECT_SETS)}), categories such as "
            "'bottle,mug', a folder or a manifest"
        )
    tokens = [t.strip().lower() for t in arg.split(",")]
    if up is not None and (arg in OBJECT_SETS or all(t in ALL_CATEGORIES for t in tokens)):
        raise TactbenchError(
            f"--up-axis is for mesh files; {arg!r} fixes its own orientation (+y up, and the "
            "up column of assets/meshes/manifest.csv); drop --up-axis")
    if arg in OBJECT_SETS:
        return _truncate(object_set(arg), per_category)
    if all(t in ALL_CATEGORIES for t in tokens):
        n = DEFAULT_PER_CATEGORY if per_category is None else int(per_category)
        if isinstance(first_seed, bool) or not isinstance(first_seed, int) or first_seed < 0:
            raise TactbenchError(f"the first seed must be a whole number >= 0, got {first_seed}")
        if first_seed < TRAIN_SEED_START < first_seed + n:
            raise TactbenchError(
                f"seeds {first_seed}..{first_seed + n - 1} would reach the training seeds "
                f"({TRAIN_SEED_START}+); ask for fewer objects or start at {TRAIN_SEED_START}"
            )
        return _procedural(list(dict.fromkeys(tokens)), n, first_seed)
    path = Path(arg).expanduser()
    axis = up or "y"
    if path.is_dir():
        return _truncate(specs_from_folder(path, axis), per_category)
    if path.is_file():
        if path.suffix.lower() in MANIFEST_SUFFIXES:
            return _truncate(specs_from_manifest(path, axis), per_category)
        return specs_from_file(path, axis)
    if re.fullmatch(r"[A-Za-z0-9_\-, ]+", arg) and not any(c in arg for c in "/\\."):
        unknown = [t for t in tokens if t not in ALL_CATEGORIES]
        raise TactbenchError(
            f"unknown shape category {', '.join(repr(u) for u in unknown)}; valid categories "
            f"are {', '.join(ALL_CATEGORIES)} (or a named set {', '.join(OBJECT_SETS)}, a "
            "folder or a manifest)"
        )
    raise TactbenchError(
        f"shapes path {arg} does not exist; give an existing folder, mesh file or manifest, "
        f"a named set ({', '.join(OBJECT_SETS)}) or categories ({', '.join(CATEGORIES)})"
    )


def _refuse_point_cloud(path: Path) -> None:
    """A file of vertices without faces loads as an empty mesh: name what it really holds."""
    try:
        raw = trimesh.load(path, process=False)
    except Exception:  # noqa: BLE001 - the forced load above already read it; keep its verdict
        return
    n = len(getattr(raw, "vertices", []))
    if n and not len(getattr(raw, "faces", [])):
        raise TactbenchError(f"mesh file {path} has {n} vertices but no faces (a point cloud); "
                             "export the object as a triangle mesh")


def load_object_mesh(spec: ObjectSpec) -> tuple[trimesh.Trimesh, list[str]]:
    """The object's mesh in the normalised frame (bbox centre 0, bbox diagonal 1) and warnings.

    Procedural objects come from ``make_shape``; files are read with trimesh (scenes are
    concatenated), repaired and checked by ``validate_mesh``, then normalised.
    """
    if spec.source == PROCEDURAL:
        if spec.seed is None:
            raise TactbenchError(f"procedural object {spec.object_id} has no seed")
        shape = make_shape(spec.category, int(spec.seed))
        return (shape if spec.up == "y" else normalize_mesh(turn_up(shape, spec.up))[0]), []
    path = Path(spec.path or spec.source)
    if not path.is_file():
        raise TactbenchError(f"mesh file {path} does not exist; fix the path or the manifest")
    try:
        loaded = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # any loader failure is a bad-input problem
        raise TactbenchError(
            f"cannot read mesh file {path}: {short_reason(exc)}; check that it is a valid "
            f"{path.suffix or 'mesh'} file or convert it to .obj/.ply/.stl"
        ) from None
    if isinstance(loaded, trimesh.Trimesh) and len(loaded.vertices) == 0:
        _refuse_point_cloud(path)
    if not isinstance(loaded, trimesh.Trimesh):
        raise TactbenchError(
            f"mesh file {path} holds no triangle mesh ({type(loaded).__name__}); export the "
            "object as a triangle mesh"
        )
    mesh = trimesh.Trimesh(
        vertices=np.asarray(loaded.vertices, dtype=np.float64),
        faces=np.asarray(loaded.faces, dtype=np.int64),
        process=False,
    )
    warnings = validate_mesh(mesh, str(path))
    normalised, _, _ = normalize_mesh(turn_up(mesh, spec.up))
    return normalised, warnings
