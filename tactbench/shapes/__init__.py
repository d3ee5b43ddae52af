"""Shapes: procedural benchmark objects, user meshes, normalisation and object sets.

Every mesh handed on is in the normalised frame (bounding-box centre at the origin,
bounding-box diagonal 1; vessels and guitars stand along +y). ``EXTRA_CATEGORIES`` are six
more procedural categories (not in the benchmark) for training the normal-map prior;
``OPEN_CATEGORIES`` four that no model trains on (the ``open-v1`` set only).
"""

from tactbench.shapes.files import MESH_SUFFIXES, SHAPENET_SYNSETS
from tactbench.shapes.normalize import normalize_mesh, validate_mesh
from tactbench.shapes.procedural import (
    ALL_CATEGORIES,
    CATEGORIES,
    EXTRA_CATEGORIES,
    OPEN_CATEGORIES,
    PRIOR_CATEGORIES,
    PRIOR_PROMPTS,
    PROMPTS,
    describe,
    make_shape,
    rng_for,
    sample_params,
)
from tactbench.shapes.sets import (
    OBJECT_SETS,
    load_object_mesh,
    object_set,
    resolve_shapes,
    train_seeds,
)
from tactbench.shapes.specs import ObjectSpec, ShapeWarning

__all__ = [
    "ALL_CATEGORIES",
    "CATEGORIES",
    "EXTRA_CATEGORIES",
    "OPEN_CATEGORIES",
    "MESH_SUFFIXES",
    "OBJECT_SETS",
    "PRIOR_CATEGORIES",
    "PRIOR_PROMPTS",
    "PROMPTS",
    "SHAPENET_SYNSETS",
    "ObjectSpec",
    "ShapeWarning",
    "describe",
    "load_object_mesh",
    "make_shape",
    "normalize_mesh",
    "object_set",
    "resolve_shapes",
    "rng_for",
    "sample_params",
    "train_seeds",
    "validate_mesh",
]
