"""Collect user meshes: a folder (plain or ShapeNetCore.v2 layout) or a CSV / JSON manifest."""

from __future__ import annotations

import csv
import json
import re
import warnings
from pathlib import Path

import trimesh

from tactbench.errors import TactbenchError
from tactbench.shapes.procedural import CATEGORIES
from tactbench.shapes.specs import ObjectSpec, ShapeWarning, dedupe_ids, prompt_for, safe_id

MESH_SUFFIXES = (".obj", ".ply", ".stl", ".off", ".glb")
MANIFEST_SUFFIXES = (".csv", ".json")
# up: the mesh axis that points up (default: --up-axis, else y); origin and licence are
# recorded for the reader only (the shipped open-v1 manifest has them).
MANIFEST_COLUMNS = ("path", "category", "prompt", "object_id", "id", "up", "origin", "licence")
SHAPENET_SYNSETS: dict[str, str] = {
    "02876657": "bottle",
    "02880940": "bowl",
    "02942699": "camera",
    "03467517": "guitar",
    "03593526": "jar",
    "03797390": "mug",
}
_SYNSET = re.compile(r"\d{8}")


def _folder_category(folder_name: str) -> str:
    name = folder_name.lower()
    if name in CATEGORIES:
        return name
    return SHAPENET_SYNSETS.get(name, "unknown")


def _file_spec(path: Path, category: str, prompt: str | None, object_id: str,
               up: str = "y") -> ObjectSpec:
    source = str(path)
    return ObjectSpec(object_id, category, prompt or prompt_for(category), source, None, source,
                      up)


def specs_from_file(path: Path, up: str = "y") -> list[ObjectSpec]:
    """One spec for a single mesh file; category from its parent folder name."""
    path = path.resolve()
    category = _folder_category(path.parent.name)
    return [_file_spec(path, category, None, safe_id(path.stem), up)]


def specs_from_folder(folder: Path, up: str = "y") -> list[ObjectSpec]:
    """Specs of every mesh below ``folder`` (recursive, sorted by relative path).

    ShapeNetCore.v2 files ``<synset>/<id>/models/model_normalized.obj`` take their category
    from the synset (ids ``<synset>-<id>``); files of unknown synsets are skipped with a
    ``ShapeWarning``. Other files take their category from the parent folder name when it is
    a benchmark category (else "unknown", prompt "an object") and a sanitised stem as id.
    """
    folder = folder.resolve()
    files = sorted(
        (p for p in folder.rglob("*") if p.is_file() and p.suffix.lower() in MESH_SUFFIXES),
        key=lambda p: p.relative_to(folder).as_posix(),
    )
    if not files:
        raise TactbenchError(
            f"folder {folder} holds no mesh files ({', '.join(MESH_SUFFIXES)}); point to a folder "
            "with meshes, a manifest (.csv/.json) or a named set such as 'bench-v1'"
        )
    rows: list[tuple[Path, str, str]] = []
    skipped: dict[str, int] = {}
    for p in files:
        parts = p.parts
        is_shapenet = (
            p.name == "model_normalized.obj"
            and len(parts) >= 4
            and parts[-2] == "models"
            and _SYNSET.fullmatch(parts[-4]) is not None
        )
        if is_shapenet:
            synset, model = parts[-4], parts[-3]
            if synset not in SHAPENET_SYNSETS:
                skipped[synset] = skipped.get(synset, 0) + 1
                continue
            rows.append((p, SHAPENET_SYNSETS[synset], f"{synset}-{safe_id(model)}"))
        else:
            rows.append((p, _folder_category(p.parent.name), safe_id(p.stem)))
    for synset, n in sorted(skipped.items()):
        warnings.warn(
            f"skipped {n} ShapeNet model(s) of synset {synset}, which is not one of the "
            f"benchmark categories ({', '.join(f'{k} {v}' for k, v in SHAPENET_SYNSETS.items())})",
            ShapeWarning,
            stacklevel=3,
        )
    if not rows:
        raise TactbenchError(
            f"folder {folder} holds no meshes of a known ShapeNet synset; point to the synset "
            f"folders of {', '.join(CATEGORIES)}"
        )
    ids = dedupe_ids(r[2] for r in rows)
    return [_file_spec(p, cat, None, oid, up) for (p, cat, _), oid in zip(rows, ids, strict=True)]


def _read_manifest_rows(manifest: Path) -> list[dict]:
    try:
        text = manifest.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise TactbenchError(f"cannot read manifest {manifest}: {exc}") from None
    if manifest.suffix.lower() == ".csv":
        reader = csv.DictReader(text.splitlines())
        try:
            rows = [
                {(k or "").strip().lower(): (v or "").strip() for k, v in row.items()}
                for row in reader
                if any((v or "").strip() for v in row.values())
            ]
        except csv.Error as exc:  # a NUL byte, a field over the csv module's size limit
            raise TactbenchError(f"manifest {manifest} line {reader.line_num}: {exc}; fix that "
                                 "line (prompts are short text without control characters)"
                                 ) from None
        fields = [f.strip().lower() for f in (reader.fieldnames or [])]
        if "path" not in fields:
            raise TactbenchError(
                f"manifest {manifest} has no 'path' column; give a header line such as "
                "'path,category,prompt'"
            )
        _check_columns(manifest, fields)
        return rows
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise TactbenchError(f"manifest {manifest} is not valid JSON ({exc})") from None
    if isinstance(data, dict):
        data = data.get("objects")
    if not isinstance(data, list) or not all(isinstance(r, dict) for r in data):
        raise TactbenchError(
            f"manifest {manifest} must hold a list of objects like "
            '[{"path": "a.obj", "category": "mug"}] (or {"objects": [...]})'
        )
    rows = [
        {str(k).lower(): ("" if v is None else str(v)).strip() for k, v in r.items()} for r in data
    ]
    _check_columns(manifest, sorted({k for r in rows for k in r}))
    return rows


def _check_columns(manifest: Path, fields: list[str]) -> None:
    """An unknown column is a typo (``catgory``) that would silently drop a setting."""
    unknown = [f for f in fields if f not in MANIFEST_COLUMNS]
    if unknown:
        raise TactbenchError(
            f"manifest {manifest} has unknown column {unknown[0]!r}; the columns are "
            f"{', '.join(MANIFEST_COLUMNS)}"
        )


def specs_from_manifest(manifest: Path, up: str = "y") -> list[ObjectSpec]:
    """Specs from a .csv / .json manifest with path, category and optional prompt, object_id,
    up (the mesh axis that points up; ``up`` where a row has none).

    Relative paths are relative to the manifest's folder. A missing category becomes
    "unknown"; a missing prompt comes from the category.
    """
    manifest = manifest.resolve()
    rows = _read_manifest_rows(manifest)
    if not rows:
        raise TactbenchError(f"manifest {manifest} lists no objects; add one row per mesh")
    formats = {f".{f.lower()}" for f in trimesh.available_formats()}
    out = []
    for i, row in enumerate(rows, start=1):
        if not row.get("path"):
            raise TactbenchError(
                f"manifest {manifest}: entry {i} has no path; give every row a path"
            )
        path = Path(row["path"]).expanduser()
        if not path.is_absolute():
            path = manifest.parent / path
        path = path.resolve()
        if not path.is_file():
            raise TactbenchError(
                f"manifest {manifest}: entry {i}: mesh file {path} does not exist; fix the path "
                "(relative paths are relative to the manifest)"
            )
        if path.suffix.lower() not in formats:
            raise TactbenchError(
                f"manifest {manifest}: entry {i}: {path.name} is not a mesh format trimesh reads; "
                f"convert it to one of {', '.join(MESH_SUFFIXES)}"
            )
        category = row.get("category", "").lower() or "unknown"
        out.append(
            (
                path,
                category,
                row.get("prompt") or None,
                safe_id(row.get("object_id") or row.get("id") or path.stem),
                (row.get("up") or up).lower(),
            )
        )
    ids = dedupe_ids(r[3] for r in out)
    return [_file_spec(p, c, pr, oid, u) for (p, c, pr, _, u), oid in zip(out, ids, strict=True)]
