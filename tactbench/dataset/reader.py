"""Read a tactbench HDF5 touch dataset (schema v1 or v2) into ObjectRecords.

Every problem with the file a user passes (missing, not HDF5, corrupt, other format, newer
schema, unknown object, too many touches asked) raises a one-line TactbenchError.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from tactbench.dataset._fs import is_locked, list_parts, partial_dir_for
from tactbench.dataset.records import ObjectRecord, TouchSet
from tactbench.dataset.schema import (
    ATTR_FORMAT,
    ATTR_SCHEMA_VERSION,
    FORMAT_NAME,
    MESH_FIELDS,
    MESH_GROUP,
    NO_CONTACT_FIELD,
    NO_SEED,
    OBJECTS_GROUP,
    OPTIONAL_TOUCH_FIELDS,
    RESERVED_ROOT_ATTRS,
    SCHEMA_VERSION,
    TOUCH_FIELDS,
    TOUCHES_GROUP,
    from_json,
)
from tactbench.errors import TactbenchError, short_reason

READ_FIX = "pass a dataset written by `tactbench generate`"


def open_h5(path: Path, fix: str) -> h5py.File:
    """Open ``path`` read-only as HDF5, turning h5py's OSError into a one-line TactbenchError."""
    if path.is_dir():
        raise TactbenchError(f"{path} is a folder, not a dataset file; {fix}")
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        reason = "not an HDF5 file" if not _has_hdf5_signature(path) else "corrupt or truncated"
        raise TactbenchError(
            f"{path} is not a readable HDF5 file ({reason}: {short_reason(exc)}); {fix}"
        ) from None


def _has_hdf5_signature(path: Path) -> bool:
    try:
        return bool(h5py.is_hdf5(path))
    except OSError:
        return False


def check_format(f: h5py.File, path: Path, fix: str, fmt: str = FORMAT_NAME) -> int:
    """Check the root ``format``/``schema_version`` attributes; returns the schema version."""
    found = f.attrs.get(ATTR_FORMAT)
    if isinstance(found, bytes):
        found = found.decode("utf-8", "replace")
    if found is None:
        raise TactbenchError(
            f"{path} is an HDF5 file but not a tactbench dataset (no 'format' attribute); {fix}"
        )
    if found != fmt:
        raise TactbenchError(
            f"{path} is an HDF5 file of format {found!r}, not a tactbench dataset ({fmt!r}); "
            f"{fix}"
        )
    version = f.attrs.get(ATTR_SCHEMA_VERSION)
    if isinstance(version, (np.integer, int)) and not isinstance(version, bool):
        version = int(version)
    else:
        version = None
    if version is None or version < 1:
        raise TactbenchError(f"{path} has no valid schema_version attribute; {fix}")
    if version > SCHEMA_VERSION:
        raise TactbenchError(
            f"{path} uses dataset schema v{version} but this tactbench reads up to "
            f"v{SCHEMA_VERSION}; upgrade tactbench"
        )
    return version


def _layout_problem(group: h5py.Group) -> str | None:
    """What is wrong with the dtypes and shapes of an object's arrays (from the file's
    metadata, nothing read), as records would find on reading; None when all fit."""
    dims: dict[str, int] = {}
    for parent, specs in ((MESH_GROUP, MESH_FIELDS), (TOUCHES_GROUP, TOUCH_FIELDS)):
        for spec in specs:
            data = group[parent][spec.name]
            kind, want = data.dtype.kind, spec.file_dtype.kind
            if (want == "u" and data.dtype != spec.file_dtype) or (want == "f" and kind != "f") \
                    or (want in "bi" and kind not in "biu"):
                return f"{spec.name} is {data.dtype}, expected {spec.file_dtype}"
            if data.ndim != 1 + len(spec.tail):
                return f"{spec.name} has shape {data.shape}, expected {1 + len(spec.tail)} axes"
            for size, label in zip(data.shape[1:], spec.tail, strict=True):
                if isinstance(label, int) and size != label:
                    want = ", ".join(map(str, ("K", *spec.tail)))
                    return f"{spec.name} has shape {data.shape}, expected ({want})"
                if isinstance(label, str) and dims.setdefault(label, size) != size:
                    return f"{spec.name} has {label}={size}, other arrays {label}={dims[label]}"
    return None


def _content_problem(group: h5py.Group) -> str | None:
    """Touch counts that disagree, or non-finite vertices or poses; None when all fit."""
    k = int(group.attrs["n_touches"])
    lengths = {s.name: group[TOUCHES_GROUP][s.name].shape[0]
               for s in TOUCH_FIELDS + OPTIONAL_TOUCH_FIELDS if s.name in group[TOUCHES_GROUP]}
    short = [n for n, v in lengths.items() if v != k]
    if short:
        return f"n_touches says {k} but {short[0]} holds {lengths[short[0]]} touches"
    if not np.isfinite(group[MESH_GROUP]["vertices"][()]).all():
        return "its mesh vertices hold NaN or infinite values"
    if not np.isfinite(group[TOUCHES_GROUP]["pose"][()]).all():
        return "a touch pose holds NaN or infinite values"
    return None


def root_attrs(f: h5py.File) -> dict[str, Any]:
    """Root attributes with the caller's JSON settings parsed and numpy scalars made Python."""
    out: dict[str, Any] = {}
    for key in sorted(f.attrs):
        value = _py(f.attrs[key])
        if key not in RESERVED_ROOT_ATTRS and isinstance(value, str):
            try:
                value = from_json(value)
            except ValueError:
                pass
        out[key] = value
    return out


def _py(value: Any) -> Any:
    if isinstance(value, bytes):
        return value.decode("utf-8")
    if isinstance(value, np.generic):
        return value.item()
    return value


def read_object(group: h5py.Group, touches: int | None = None) -> ObjectRecord:
    """Build an ObjectRecord from an ``/objects/<id>`` group, reading the first ``touches``."""
    a = group.attrs
    k = int(a["n_touches"]) if touches is None else touches
    tg = group[TOUCHES_GROUP]
    arrays = {s.name: tg[s.name][:k] for s in TOUCH_FIELDS}
    arrays.update({s.name: tg[s.name][:k] for s in OPTIONAL_TOUCH_FIELDS if s.name in tg})
    if NO_CONTACT_FIELD.name in group:  # schema v2
        arrays[NO_CONTACT_FIELD.name] = group[NO_CONTACT_FIELD.name][()]
    seed = int(a["seed"])
    return ObjectRecord(
        object_id=_py(a["object_id"]),
        category=_py(a["category"]),
        prompt=_py(a["prompt"]),
        source=_py(a["source"]),
        seed=None if seed == NO_SEED else seed,
        scale=float(a["scale"]),
        vertices=group[MESH_GROUP]["vertices"][()],
        faces=group[MESH_GROUP]["faces"][()],
        touches=TouchSet(**arrays),
        warnings=tuple(from_json(_py(a["warnings"]))),
        up=_py(a.get("up", "y")),
    )


class Dataset:
    """An open tactbench dataset file; use as a context manager or call :meth:`close`."""

    def __init__(self, path: Path, file: h5py.File) -> None:
        self.path = path
        self._file = file
        self.schema_version = check_format(file, path, READ_FIX)
        if OBJECTS_GROUP not in file:
            file.close()
            raise TactbenchError(f"{path} has no '{OBJECTS_GROUP}' group (damaged); {READ_FIX}")
        self.attrs: dict[str, Any] = root_attrs(file)
        self.object_ids: list[str] = list(file[OBJECTS_GROUP].keys())
        sensor = self.attrs.get("sensor")
        if sensor is not None and not isinstance(sensor, dict):
            file.close()
            raise TactbenchError(f"{path}: the root attribute 'sensor' is not a sensor "
                                 f"description (damaged); {READ_FIX}")

    @property
    def sensor(self) -> dict[str, Any]:
        """The sensor description (SensorSpec.to_dict()) the touches were simulated with."""
        value = self.attrs.get("sensor", {})
        return value if isinstance(value, dict) else {}

    def __enter__(self) -> Dataset:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self._file.id.valid:
            self._file.close()

    def __len__(self) -> int:
        return len(self.object_ids)

    def __contains__(self, object_id: object) -> bool:
        return object_id in self.object_ids

    def __iter__(self) -> Iterator[ObjectRecord]:
        """All records in file order (each read in full)."""
        for oid in self.object_ids:
            yield self.read(oid)

    def _group(self, object_id: str) -> h5py.Group:
        if not self._file.id.valid:
            raise ValueError(f"dataset {self.path} is closed")
        if object_id not in self.object_ids:
            some = ", ".join(self.object_ids[:5]) + (", ..." if len(self) > 5 else "")
            hint = f"it has {len(self)} objects: {some}" if self.object_ids else "it is empty"
            raise TactbenchError(
                f"object {object_id!r} is not in {self.path}; {hint} (see `tactbench info`)"
            )
        return self._file[OBJECTS_GROUP][object_id]

    def check(self, object_id: str) -> None:
        """Raise TactbenchError if the object is damaged in ways a method could not notice.

        Checks the arrays' dtypes and shapes as reading them would, that every touch array
        holds ``n_touches`` rows, and that the mesh vertices and the touch poses are finite (a
        NaN pose or vertex would give a silently wrong score).
        """
        g = self._group(object_id)
        try:
            problem = _layout_problem(g) or _content_problem(g)
        except (KeyError, OSError, ValueError) as exc:
            problem = short_reason(exc)
        if problem:
            raise TactbenchError(f"cannot read object {object_id!r} from {self.path} (damaged: "
                                 f"{problem}); regenerate it with `tactbench generate`")

    def stored_digest(self, object_id: str) -> str:
        """The content digest stored at generation (``dataset.digest``); "" in older files."""
        return str(_py(self._group(object_id).attrs.get("digest", "")))

    def n_touches(self, object_id: str) -> int:
        """Number of touches stored for ``object_id``."""
        return int(self._group(object_id).attrs["n_touches"])

    def read(self, object_id: str, touches: int | None = None) -> ObjectRecord:
        """Read one object; ``touches`` limits it to the first that many stored touches."""
        group = self._group(object_id)
        stored = int(group.attrs["n_touches"])
        if touches is not None:
            if isinstance(touches, bool) or not isinstance(touches, (int, np.integer)):
                raise TactbenchError(f"touches must be a whole number, got {touches!r}")
            touches = int(touches)
            if touches < 0:
                raise TactbenchError(f"touches must be >= 0, got {touches}")
            if touches > stored:
                raise TactbenchError(
                    f"object {object_id!r} in {self.path} has only {stored} touches stored but "
                    f"{touches} were asked for; ask for at most {stored} or regenerate with more"
                )
        try:
            return read_object(group, touches)
        except (KeyError, OSError, ValueError) as exc:
            raise TactbenchError(
                f"cannot read object {object_id!r} from {self.path} (damaged: "
                f"{short_reason(exc)}); regenerate it with `tactbench generate`"
            ) from None

    def summary(self) -> list[dict[str, Any]]:
        """One cheap dict per object (attributes, array shapes, contact areas and press depths).

        Keys: object_id, category, prompt, source, seed, up, scale (m per normalised unit),
        n_touches, n_vertices, n_faces, image_shape [H, W], mean_contact_area_mm2,
        mean_press_depth_mm (NaN when no touches), n_warnings.
        """
        rows = []
        for oid in self.object_ids:
            self.check(oid)
            g = self._group(oid)
            a = g.attrs
            try:
                areas = np.asarray(g[TOUCHES_GROUP]["contact_area"][()], dtype=np.float64)
                press = np.asarray(g[TOUCHES_GROUP]["press_depth"][()], dtype=np.float64)
                rgb_shape = g[TOUCHES_GROUP]["rgb"].shape
                seed = int(a["seed"])
                rows.append({
                    "object_id": oid,
                    "category": _py(a["category"]),
                    "prompt": _py(a["prompt"]),
                    "source": _py(a["source"]),
                    "seed": None if seed == NO_SEED else seed,
                    "up": _py(a.get("up", "y")),
                    "scale": float(a["scale"]),
                    "n_touches": int(a["n_touches"]),
                    "n_vertices": int(g[MESH_GROUP]["vertices"].shape[0]),
                    "n_faces": int(g[MESH_GROUP]["faces"].shape[0]),
                    "image_shape": [int(rgb_shape[1]), int(rgb_shape[2])],
                    "mean_contact_area_mm2": float(areas.mean() * 1e6) if areas.size else
                    float("nan"),
                    "mean_press_depth_mm": float(press.mean() * 1e3) if press.size else
                    float("nan"),
                    "n_warnings": len(from_json(_py(a["warnings"]))),
                    "digest": str(_py(a.get("digest", ""))),
                })
            except (KeyError, OSError, ValueError) as exc:
                raise TactbenchError(
                    f"cannot read object {oid!r} from {self.path} (damaged: {short_reason(exc)}); "
                    f"regenerate it with `tactbench generate`"
                ) from None
        return rows


def open_dataset(path: str | os.PathLike) -> Dataset:
    """Open a dataset written by ``tactbench generate`` (read-only)."""
    p = Path(path)
    if not p.exists():
        partial = partial_dir_for(p)
        if partial.is_dir():
            n = len(list_parts(partial))
            if is_locked(partial):
                raise TactbenchError(
                    f"{p} is still being generated ({n} objects done so far in {partial}); "
                    f"wait for `tactbench generate` to finish"
                )
            raise TactbenchError(
                f"generation of {p} was interrupted ({n} objects done in {partial}); "
                f"rerun the same `tactbench generate` command to resume it"
            )
        raise TactbenchError(
            f"dataset {p} not found; check the path or create it with "
            f"`tactbench generate --out {p}`"
        )
    f = open_h5(p, READ_FIX)
    try:
        return Dataset(p, f)
    except BaseException:
        if f.id.valid:
            f.close()
        raise
