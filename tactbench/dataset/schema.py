"""HDF5 schema v2 of a tactbench touch dataset: names, dtypes, shapes, units and JSON attributes.

The layout is documented for users in ``docs/dataset.md``; this module is its single source of
truth in code (the writer, the reader and the record validation all use these tables).
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

FORMAT_NAME = "tactbench-touches"
PART_FORMAT_NAME = "tactbench-touches-part"
SCHEMA_VERSION = 2  # v2 adds the no-contact frame; v1 files stay readable

# Root attributes written by the writer itself.
ATTR_FORMAT = "format"
ATTR_SCHEMA_VERSION = "schema_version"
ATTR_VERSION = "tactbench_version"
ATTR_CREATED = "created"
RESERVED_ROOT_ATTRS = (ATTR_FORMAT, ATTR_SCHEMA_VERSION, ATTR_VERSION, ATTR_CREATED)
# Root attributes the caller must provide (each caller attribute is stored as a JSON string).
# `tactbench generate` also passes "generator" (its config) and "calibration" (a description).
REQUIRED_SETTINGS = ("sensor",)
# Caller attributes that record versions: stored, refreshed on merge, not compared on resume.
VOLATILE_SETTINGS = ("package_version",)

OBJECTS_GROUP = "objects"
MESH_GROUP = "mesh"
TOUCHES_GROUP = "touches"

# Per-object group attributes.
OBJECT_ATTRS = (
    "object_id", "category", "prompt", "source", "seed", "scale", "n_touches", "warnings",
)
NO_SEED = -1

GZIP_LEVEL = 4


@dataclass(frozen=True)
class FieldSpec:
    """One array of the schema.

    Attributes:
        name: dataset name inside its group.
        dtype: in-memory numpy dtype of the record field.
        file_dtype: dtype stored in the HDF5 file (differs only for bool masks, stored uint8).
        tail: shape after the leading axis; "H"/"W" are the image rows/cols.
        units: physical units ("" for dimensionless).
        frame: coordinate frame the values are expressed in ("" when not applicable).
        image: True for per-pixel arrays (chunked one touch per chunk and gzip-compressed).
    """

    name: str
    dtype: np.dtype
    file_dtype: np.dtype
    tail: tuple[int | str, ...]
    units: str
    frame: str
    image: bool


def _f(name: str, dtype: Any, tail: tuple, units: str, frame: str, image: bool,
       file_dtype: Any = None) -> FieldSpec:
    dt = np.dtype(dtype)
    return FieldSpec(name, dt, np.dtype(file_dtype) if file_dtype else dt, tail, units, frame,
                     image)


# Arrays under /objects/<id>/touches; the leading axis is the touch index K.
TOUCH_FIELDS: tuple[FieldSpec, ...] = (
    _f("rgb", np.uint8, ("H", "W", 3), "", "image", True),
    _f("height", np.float32, ("H", "W"), "m", "sensor", True),
    _f("gel", np.float32, ("H", "W"), "m", "sensor", True),
    _f("depth", np.float32, ("H", "W"), "m", "camera", True),
    _f("normal", np.float32, ("H", "W", 3), "", "sensor", True),
    _f("mask", np.bool_, ("H", "W"), "", "image", True, file_dtype=np.uint8),
    _f("pose", np.float64, (4, 4), "m", "world_T_sensor", False),
    _f("press_depth", np.float32, (), "m", "", False),
    _f("contact_area", np.float32, (), "m^2", "", False),
    _f("contact_point", np.float64, (3,), "m", "world", False),
)
TOUCH_FIELD_NAMES = tuple(f.name for f in TOUCH_FIELDS)

# Optional per-touch arrays under /objects/<id>/touches, present when the touches carry them.
# approach_start: where the sensor's straight approach to each touch began (world metres). The
# tube the sensor's footprint swept from there along the line to the contact point was free of
# the object up to APPROACH_CLEARANCE before the contact point. Active touch records it
# (tactbench.active: the whole path from the workspace sphere when the simulator found it clear,
# else the last standoff); `generate` does not.
OPTIONAL_TOUCH_FIELDS: tuple[FieldSpec, ...] = (
    _f("approach_start", np.float64, (3,), "m", "world", False),
)
APPROACH_CLEARANCE = 5e-3  # metres before the contact point where the free tube ends

# /objects/<id>/no_contact (schema v2): the sensor's image with nothing touching it, as a real
# sensor gives it and as learned perception needs it; one (H, W, 3) frame, no leading axis.
NO_CONTACT_FIELD = _f("no_contact", np.uint8, ("H", "W", 3), "", "image", True)

# Arrays under /objects/<id>/mesh; the leading axis is V (vertices) or F (faces).
MESH_FIELDS: tuple[FieldSpec, ...] = (
    _f("vertices", np.float64, (3,), "normalised", "normalised", False),
    _f("faces", np.int32, (3,), "", "", False),
)


def to_json(value: Any) -> str:
    """Canonical JSON text (sorted keys) of a JSON-serialisable value.

    Objects with a ``to_dict()`` method (e.g. SensorSpec), numpy values and paths are converted.
    Non-finite floats are written as Python's json writes them (``Infinity``, ``NaN``).
    """
    if hasattr(value, "to_dict"):
        value = value.to_dict()
    try:
        return json.dumps(value, sort_keys=True, default=_json_default)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"dataset attribute is not JSON-serialisable: {exc}") from None


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if hasattr(obj, "to_dict"):
        return obj.to_dict()
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    raise TypeError(f"{type(obj).__name__} {obj!r}")


def from_json(text: Any) -> Any:
    """Parse a JSON attribute written by :func:`to_json` (bytes or str)."""
    if isinstance(text, bytes):
        text = text.decode("utf-8")
    return json.loads(text)


def normalise_settings(attrs: dict[str, Any]) -> dict[str, Any]:
    """Validate caller root attributes and return their JSON round-tripped values.

    ``attrs`` must hold at least the keys in REQUIRED_SETTINGS and none of the reserved keys.
    The result compares equal to what the reader parses back from the file.
    """
    if not isinstance(attrs, dict):
        raise ValueError(f"dataset attrs must be a dict, got {type(attrs).__name__}")
    missing = [k for k in REQUIRED_SETTINGS if k not in attrs]
    if missing:
        raise ValueError(f"dataset attrs lack required keys {missing}")
    reserved = [k for k in attrs if k in RESERVED_ROOT_ATTRS]
    if reserved:
        raise ValueError(f"dataset attrs may not set reserved keys {reserved}")
    bad = [k for k in attrs if not isinstance(k, str) or not k or "/" in k]
    if bad:
        raise ValueError(f"dataset attr names must be non-empty strings without '/': {bad}")
    return {k: from_json(to_json(attrs[k])) for k in sorted(attrs)}


def settings_diff(old: dict[str, Any], new: dict[str, Any], prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two (nested) settings dicts, sorted."""
    out: list[str] = []
    for key in sorted(set(old) | set(new)):
        name = f"{prefix}{key}"
        if key not in old or key not in new:
            out.append(name)
        elif isinstance(old[key], dict) and isinstance(new[key], dict):
            out.extend(settings_diff(old[key], new[key], prefix=f"{name}."))
        elif not _same(old[key], new[key]):
            out.append(name)
    return out


def _same(a: Any, b: Any) -> bool:
    """JSON equality where 1 == 1.0 and NaN == NaN but True != 1."""
    if isinstance(a, bool) or isinstance(b, bool):
        return type(a) is type(b) and a == b
    if isinstance(a, float) and isinstance(b, float) and a != a and b != b:
        return True
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    return a == b


def created_timestamp() -> str:
    """ISO 8601 UTC creation time; honours SOURCE_DATE_EPOCH for byte-reproducible files."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    try:
        seconds = float(epoch) if epoch else time.time()
    except ValueError:
        seconds = time.time()
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(seconds))
