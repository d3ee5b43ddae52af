"""Crash-safe, resumable writing of a tactbench HDF5 touch dataset.

Design: every object is written to its own temporary HDF5 file in the sidecar folder
``<path>.partial/`` and atomically renamed to ``<object_id>.h5`` once complete (so a part file
with that name is always complete). Closing the writer merges the objects of an existing final
file plus all parts into ``<path>.tmp``, renames that onto ``path`` and removes the sidecar.
A process killed at any moment therefore loses at most the objects in progress, and ``path``
only ever holds a complete, merged file. Worker processes write parts with :func:`write_part`.
"""

from __future__ import annotations

import io
import json
import os
import secrets
import shutil
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from tactbench import __version__
from tactbench.dataset._fs import (
    SETTINGS_NAME,
    fsync_dir,
    fsync_file,
    list_parts,
    part_path,
    partial_dir_for,
    tmp_path_for,
    try_lock,
    unlock,
)
from tactbench.dataset.digest import object_digest
from tactbench.dataset.reader import check_format, open_h5, root_attrs
from tactbench.dataset.records import ObjectRecord
from tactbench.dataset.schema import (
    ATTR_CREATED,
    ATTR_FORMAT,
    ATTR_SCHEMA_VERSION,
    ATTR_VERSION,
    FORMAT_NAME,
    GZIP_LEVEL,
    MESH_FIELDS,
    MESH_GROUP,
    NO_CONTACT_FIELD,
    NO_SEED,
    OBJECTS_GROUP,
    PART_FORMAT_NAME,
    RESERVED_ROOT_ATTRS,
    SCHEMA_VERSION,
    TOUCH_FIELDS,
    TOUCHES_GROUP,
    VOLATILE_SETTINGS,
    FieldSpec,
    created_timestamp,
    normalise_settings,
    settings_diff,
    to_json,
)
from tactbench.errors import TactbenchError, short_reason

WRITE_FIX = "use a new --out or delete it"


def _put(group: h5py.Group, spec: FieldSpec, arr: np.ndarray, stack: bool = True) -> None:
    data = arr.astype(spec.file_dtype, copy=False)
    kwargs: dict[str, Any] = {}
    if spec.image and data.shape[0] > 0:
        chunks = (1, *data.shape[1:]) if stack else data.shape
        kwargs = dict(chunks=chunks, compression="gzip", compression_opts=GZIP_LEVEL,
                      shuffle=True)
    ds = group.create_dataset(spec.name, data=data, track_times=False, **kwargs)
    ds.attrs["units"] = spec.units
    ds.attrs["frame"] = spec.frame


def write_object_group(parent: h5py.Group, record: ObjectRecord) -> h5py.Group:
    """Write ``record`` as the group ``parent/<object_id>`` (attributes, mesh, touches)."""
    g = parent.create_group(record.object_id)
    g.attrs["object_id"] = record.object_id
    g.attrs["category"] = record.category
    g.attrs["prompt"] = record.prompt
    g.attrs["source"] = record.source
    g.attrs["seed"] = np.int64(NO_SEED if record.seed is None else record.seed)
    g.attrs["up"] = record.up
    g.attrs["scale"] = np.float64(record.scale)
    g.attrs["n_touches"] = np.int64(len(record.touches))
    g.attrs["warnings"] = json.dumps(list(record.warnings))
    g.attrs["digest"] = object_digest(record)
    mesh = g.create_group(MESH_GROUP)
    _put(mesh, MESH_FIELDS[0], record.vertices)
    _put(mesh, MESH_FIELDS[1], record.faces)
    touches = g.create_group(TOUCHES_GROUP)
    for spec in TOUCH_FIELDS + record.touches.optional_fields():
        _put(touches, spec, getattr(record.touches, spec.name))
    if record.touches.no_contact is not None:
        _put(g, NO_CONTACT_FIELD, record.touches.no_contact, stack=False)
    return g


def write_part(partial_dir: str | os.PathLike, record: ObjectRecord) -> Path:
    """Write one complete object as ``<partial_dir>/<object_id>.h5`` (atomic; worker-safe).

    The data goes to a uniquely named temporary file first (name starts with '.'), is flushed to
    disk, then renamed; a killed process leaves at most an ignored temporary. An existing part
    of the same object is replaced. Returns the part's path.
    """
    pdir = Path(partial_dir)
    if not pdir.is_dir():
        raise FileNotFoundError(f"partial folder {pdir} does not exist; open a DatasetWriter "
                                f"first (it creates it)")
    if not isinstance(record, ObjectRecord):
        raise ValueError(f"write_part needs an ObjectRecord, got {type(record).__name__}")
    final = part_path(pdir, record.object_id)
    tmp = pdir / f".{record.object_id}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
    # Built in memory, written by Python: a full disk is an OSError here, never a crash inside
    # the HDF5 library.
    image = io.BytesIO()
    with h5py.File(image, "w") as f:
        f.attrs[ATTR_FORMAT] = PART_FORMAT_NAME
        f.attrs[ATTR_SCHEMA_VERSION] = np.int64(SCHEMA_VERSION)
        write_object_group(f.create_group(OBJECTS_GROUP), record)
    try:
        with open(tmp, "wb") as fh:
            fh.write(image.getbuffer())
        fsync_file(tmp)
        os.replace(tmp, final)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise TactbenchError(
            f"cannot write object {record.object_id} to {pdir} ({short_reason(exc)}); free "
            "disk space and rerun the same command: the objects done so far are kept"
        ) from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_dir(pdir)
    return final


def _part_ok(path: Path, object_id: str) -> bool:
    """True when a part file opens and holds a complete object group of that id."""
    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get(ATTR_FORMAT) != PART_FORMAT_NAME:
                return False
            g = f[OBJECTS_GROUP][object_id]
            n = int(g.attrs["n_touches"])
            return g.attrs["object_id"] == object_id and all(
                g[TOUCHES_GROUP][s.name].shape[0] == n for s in TOUCH_FIELDS
            ) and all(s.name in g[MESH_GROUP] for s in MESH_FIELDS)
    except (OSError, KeyError, ValueError):
        return False


def ordered_ids(ids: set[str] | list[str], order: list[str] | None) -> list[str]:
    """``ids`` in the caller's ``order``; ids it does not list follow, sorted by id."""
    rank = {oid: i for i, oid in enumerate(order or [])}
    return sorted(ids, key=lambda o: (0, rank[o], "") if o in rank else (1, 0, o))


def _mismatch(path: Path, diff: list[str]) -> TactbenchError:
    keys = ", ".join(diff[:6]) + (", ..." if len(diff) > 6 else "")
    return TactbenchError(f"{path} was generated with different settings ({keys}); {WRITE_FIX}")


class DatasetWriter:
    """Resumable, crash-safe writer of one dataset file (use as a context manager).

    Args:
        path: final ``.h5`` file. Parts live in ``<path>.partial/`` until the writer closes.
        attrs: root settings, each stored as a JSON string; must hold "sensor"
            (SensorSpec.to_dict()); ``tactbench generate`` adds "generator" (its config dict),
            "calibration" (a description dict) and "package_version". Any JSON-serialisable
            values are allowed. On resume they must equal the stored ones, except ``volatile``.
        order: default object order of the merged file (see :meth:`close`).
        volatile: keys of ``attrs`` that are not compared on resume (their new value is stored).

    Typical use::

        with DatasetWriter(out, attrs) as w:
            for spec in specs:
                if spec.object_id not in w.done_ids():
                    w.write(simulate(spec))      # or write_part(w.partial_dir, rec) in workers
    """

    def __init__(self, path: str | os.PathLike, attrs: dict[str, Any],
                 order: list[str] | None = None,
                 volatile: tuple[str, ...] = VOLATILE_SETTINGS) -> None:
        self.path = Path(path)
        self.partial_dir = partial_dir_for(self.path)
        self.settings = normalise_settings(attrs)
        self.volatile = tuple(volatile)
        self._order = list(order) if order is not None else None
        self._lock: int | None = None
        self._closed = False
        self._existing, created = self._read_existing()
        try:
            self.partial_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise TactbenchError(f"cannot create {self.partial_dir} ({short_reason(exc)}); "
                                 f"pick a writable --out") from None
        self._lock = try_lock(self.partial_dir)
        if self._lock is None:
            self._closed = True
            raise TactbenchError(f"{self.path} is being written by another tactbench process; "
                                 f"wait for it to finish or use a new --out")
        try:
            self.created = self._sync_settings_file(created)
            parts = list_parts(self.partial_dir)
            for oid, p in parts.items():
                if not _part_ok(p, oid):  # only possible after disk damage or tampering
                    p.unlink(missing_ok=True)
            self._done = set(self._existing) | set(list_parts(self.partial_dir))
        except BaseException:
            self.release()
            raise

    def _read_existing(self) -> tuple[list[str], str | None]:
        if not self.path.exists():
            return [], None
        f = open_h5(self.path, WRITE_FIX)
        try:
            version = check_format(f, self.path, WRITE_FIX)
            if version != SCHEMA_VERSION:
                raise TactbenchError(f"{self.path} uses dataset schema v{version}, this "
                                     f"tactbench writes v{SCHEMA_VERSION}; {WRITE_FIX}")
            stored = {k: v for k, v in root_attrs(f).items() if k not in RESERVED_ROOT_ATTRS}
            diff = self._diff(stored)
            if diff:
                raise _mismatch(self.path, diff)
            if OBJECTS_GROUP not in f:
                raise TactbenchError(f"{self.path} has no '{OBJECTS_GROUP}' group; {WRITE_FIX}")
            created = f.attrs.get(ATTR_CREATED)
            return list(f[OBJECTS_GROUP].keys()), created if isinstance(created, str) else None
        finally:
            f.close()

    def _diff(self, stored: dict[str, Any]) -> list[str]:
        keep = [k for k in set(stored) | set(self.settings) if k not in self.volatile]
        return settings_diff({k: stored[k] for k in keep if k in stored},
                             {k: self.settings[k] for k in keep if k in self.settings})

    def _sync_settings_file(self, created: str | None) -> str:
        """Compare with (or create) ``<partial>/settings.json``; returns the creation time."""
        sfile = self.partial_dir / SETTINGS_NAME
        if sfile.exists():
            try:
                saved = json.loads(sfile.read_text(encoding="utf-8"))
                old, old_created = saved["settings"], saved["created"]
            except (OSError, ValueError, KeyError, TypeError):
                raise TactbenchError(f"{sfile} is damaged; delete {self.partial_dir} to start "
                                     f"over or {WRITE_FIX}") from None
            diff = self._diff(old)
            if diff:
                raise _mismatch(self.path, diff)
            return created or old_created
        created = created or created_timestamp()
        text = json.dumps({"format": PART_FORMAT_NAME, "schema_version": SCHEMA_VERSION,
                           "created": created, "settings": self.settings}, sort_keys=True)
        tmp = self.partial_dir / f".{SETTINGS_NAME}.{secrets.token_hex(4)}.tmp"
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, sfile)
        return created

    def __enter__(self) -> DatasetWriter:
        return self

    def __exit__(self, exc_type: object, *rest: object) -> None:
        if exc_type is None:
            self.close()
        else:  # keep the completed parts for a later resume
            self.release()

    def __del__(self) -> None:
        lock = getattr(self, "_lock", None)
        if lock is not None:
            unlock(lock)

    def done_ids(self) -> set[str]:
        """Ids complete in the final file or as parts (skip these when resuming)."""
        return set(self._done)

    def write(self, record: ObjectRecord) -> Path:
        """Write one complete object as a part (see :func:`write_part`)."""
        if self._closed:
            raise ValueError(f"DatasetWriter for {self.path} is closed")
        sensor = self.settings.get("sensor")
        if isinstance(sensor, dict) and {"rows", "cols"} <= set(sensor):
            want = (sensor["rows"], sensor["cols"])
            if record.touches.image_shape != want:
                raise ValueError(f"object {record.object_id!r} has {record.touches.image_shape}"
                                 f" images but the sensor is {want[0]}x{want[1]}")
        out = write_part(self.partial_dir, record)
        self._done.add(record.object_id)
        return out

    def release(self) -> None:
        """Stop without merging: complete parts stay in the sidecar for a later resume."""
        unlock(self._lock)
        self._lock = None
        self._closed = True

    def close(self, order: list[str] | None = None) -> Path:
        """Merge the final file's objects and all complete parts into ``path``; remove sidecar.

        Object order: ids listed in ``order`` (default: the constructor's) first, in that order,
        then the rest sorted by id. A part replaces a same-id object of the old file.
        Returns ``path``. Idempotent.
        """
        if self._closed:
            return self.path
        order = self._order if order is None else list(order)
        try:
            parts = list_parts(self.partial_dir)
            bad = [oid for oid, p in parts.items() if not _part_ok(p, oid)]
            for oid in bad:
                parts.pop(oid).unlink(missing_ok=True)
            if bad:
                raise TactbenchError(
                    f"part(s) {', '.join(bad)} in {self.partial_dir} were damaged and have been "
                    f"removed; rerun the same command to regenerate them"
                )
            final_order = ordered_ids(set(self._existing) | set(parts), order)
            if parts or not self.path.exists() or final_order != self._existing:
                self._merge(final_order, parts)
            else:
                tmp_path_for(self.path).unlink(missing_ok=True)
            shutil.rmtree(self.partial_dir, ignore_errors=True)
        finally:
            self.release()
        return self.path

    def _merge(self, final_order: list[str], parts: dict[str, Path]) -> None:
        tmp = tmp_path_for(self.path)
        old = h5py.File(self.path, "r") if self._existing else None
        try:
            with h5py.File(tmp, "w") as out:
                out.attrs[ATTR_FORMAT] = FORMAT_NAME
                out.attrs[ATTR_SCHEMA_VERSION] = np.int64(SCHEMA_VERSION)
                out.attrs[ATTR_VERSION] = __version__
                out.attrs[ATTR_CREATED] = self.created
                for key, value in self.settings.items():
                    out.attrs[key] = to_json(value)
                objs = out.create_group(OBJECTS_GROUP, track_order=True)
                for oid in final_order:
                    if oid in parts:
                        with h5py.File(parts[oid], "r") as src:
                            src.copy(src[OBJECTS_GROUP][oid], objs, name=oid)
                    else:
                        old.copy(old[OBJECTS_GROUP][oid], objs, name=oid)
        except (OSError, RuntimeError) as exc:  # h5py reports a failed copy as RuntimeError
            tmp.unlink(missing_ok=True)
            raise TactbenchError(
                f"cannot write {self.path} ({short_reason(exc)}); free disk space "
                f"and rerun the same command: the {len(parts)} objects done are kept in "
                f"{self.partial_dir}"
            ) from None
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        finally:
            if old is not None:
                old.close()
        fsync_file(tmp)
        os.replace(tmp, self.path)
        fsync_dir(self.path.parent)
