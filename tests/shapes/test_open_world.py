"""open-v1: a fixed set (ids, mesh digests), licensed meshes, and kept out of all training."""

from __future__ import annotations

import csv
import hashlib
import json
import re
from pathlib import Path

import numpy as np
import pytest
import trimesh

from reconstruct.guidance.prior.data import PriorDataConfig
from reconstruct.methods.touchsdf.train import build_parser
from reconstruct.perception import cli as perception_cli
from tactbench.assets import assets_dir
from tactbench.errors import TactbenchError
from tactbench.shapes import (
    CATEGORIES,
    OPEN_CATEGORIES,
    PRIOR_CATEGORIES,
    ObjectSpec,
    load_object_mesh,
    object_set,
    resolve_shapes,
)
from tactbench.shapes.normalize import UP_ROTATIONS, turn_up
from tactbench.shapes.sets import CI_OPEN, open_meshes_manifest

# sha256 (first 16 hex digits) of the shipped files, and of each object's normalised mesh
# (float64 vertices then int64 faces): the set is fixed forever, like bench-v1.
FILE_DIGESTS = {
    "bunny.ply": "8f12151d2ccfcc0a",
    "concave-box.ply": "701dd5dc04ce7015",
    "duck.ply": "dd10d320de0da061",
    "nut.ply": "8fc353f1fdc0327f",
    "random-016.ply": "2054e19cb6ee3fff",
    "random-054.ply": "b084af06ba50b572",
    "random-057.ply": "b0904a99dbeceb83",
    "random-098.ply": "6e45fa827e6b1883",
    "shape-sorter.ply": "3cc5ba48673b475c",
    "soccerball.ply": "dd41fc9413ed7d74",
    "torus.ply": "c76f66e1003e46f1",
    "tray.ply": "9b67adfb293736bf",
}
MESH_DIGESTS = {
    "teapot-0000": "eeb4b05f080ca38e",
    "teapot-0001": "62392de0634c0a6d",
    "teapot-0002": "c04e15eb020aedf3",
    "bucket-0000": "fa402592dbc29a9c",
    "bucket-0001": "f5d41f25b5fee0a6",
    "bucket-0002": "12cef940ce13c3bc",
    "wineglass-0000": "f035565789e16532",
    "wineglass-0001": "ea538b1b14ef821a",
    "wineglass-0002": "382f06e25d97d37b",
    "hammer-0000": "d462a8d6da8903c4",
    "hammer-0001": "81552b6bdaca53e8",
    "hammer-0002": "4814160192d2427b",
    "bunny": "cc2003a5318d260d",
    "duck": "425a2b6bdfce64af",
    "soccerball": "278e91441557f77e",
    "torus": "e36a2ca5cdb93dd8",
    "tray": "4ca5a083cc05ae2b",
    "concave-box": "a247dafff1eb393f",
    "shape-sorter": "09a59b59259ef5a3",
    "nut": "3f529ad0b5d3d313",
    "random-016": "d4612857e56e0f12",
    "random-054": "3a60576364c93dae",
    "random-057": "7bd458fda291c052",
    "random-098": "01518877816ba1cc",
}
MESHES = assets_dir() / "meshes"


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:16]


def _manifest_rows() -> list[dict[str, str]]:
    with open(open_meshes_manifest(), newline="") as f:
        return list(csv.DictReader(f))


def test_open_v1_ids_and_file_digests_are_fixed():
    specs = object_set("open-v1")
    assert [s.object_id for s in specs] == list(MESH_DIGESTS)
    assert {p.name: _digest(p.read_bytes()) for p in MESHES.glob("*.ply")} == FILE_DIGESTS
    assert [s.object_id for s in object_set("ci-open")] == [i for i in MESH_DIGESTS if i in CI_OPEN]
    assert len(CI_OPEN) == 4 and any(s.path for s in object_set("ci-open"))


@pytest.mark.parametrize("object_id", list(MESH_DIGESTS))
def test_open_v1_meshes_are_fixed_closed_single_bodies(object_id):
    spec = next(s for s in object_set("open-v1") if s.object_id == object_id)
    mesh, warnings = load_object_mesh(spec)
    data = (np.ascontiguousarray(mesh.vertices, np.float64).tobytes()
            + np.ascontiguousarray(mesh.faces, np.int64).tobytes())
    assert _digest(data) == MESH_DIGESTS[object_id]
    assert warnings == [] and mesh.is_watertight and len(mesh.split(only_watertight=False)) == 1
    assert abs(float(np.linalg.norm(mesh.extents)) - 1.0) < 1e-6


def test_every_shipped_mesh_has_its_licence_and_origin_beside_it():
    rows = _manifest_rows()
    assert sorted(r["path"] for r in rows) == sorted(FILE_DIGESTS)
    for row in rows:
        name, file = row["licence"].split(" (")
        assert name in ("zlib", "MIT") and (MESHES / file.rstrip(")")).is_file()
        assert row["origin"].split(":")[0] in ("pybullet 3.2.7", "pyvista 0.49.3")
        assert row["prompt"] and row["up"] in UP_ROTATIONS
    listed = {r["path"] for r in rows} | {"manifest.csv", "README.md"}
    listed |= {r["licence"].split(" (")[1].rstrip(")") for r in rows}
    assert {p.name for p in MESHES.iterdir()} == listed


def test_no_open_world_category_or_mesh_reaches_training_data():
    assert not set(OPEN_CATEGORIES) & set(PRIOR_CATEGORIES)
    open_cats = {s.category for s in object_set("open-v1")}
    assert not open_cats & set(PRIOR_CATEGORIES) - {"object"}
    # the training entry points' own category lists
    assert set(PriorDataConfig().categories) == set(PRIOR_CATEGORIES)
    assert set(perception_cli.CATEGORIES.split(",")) == set(PRIOR_CATEGORIES)
    assert set(build_parser().parse_args([]).categories.split(",")) == set(CATEGORIES)
    # what the shipped weights were trained on (their manifests)
    prior = json.loads((assets_dir() / "prior" / "manifest.json").read_text())
    assert set(prior["data"]["categories"]) <= set(PRIOR_CATEGORIES)
    touchsdf = json.loads((assets_dir() / "touchsdf" / "manifest.json").read_text())
    for name, entry in touchsdf["categories"].items():
        assert set(entry.get("categories", [name])) <= set(PRIOR_CATEGORIES)
    perception = set(re.findall(r"[\w-]+", (assets_dir() / "perception" / "manifest.json")
                                .read_text()))
    ids = [r["object_id"] for r in _manifest_rows()]
    assert not perception & {*OPEN_CATEGORIES, "open-v1", "ci-open", "meshes", *ids}


def test_up_axis_turns_the_named_axis_to_plus_y():
    box = trimesh.creation.box(extents=(1.0, 2.0, 3.0))
    for up, rot in UP_ROTATIONS.items():
        assert np.isclose(np.linalg.det(rot), 1.0)
        axis = np.zeros(3)
        axis["xyz".index(up[-1])] = -1.0 if up.startswith("-") else 1.0
        assert np.allclose(rot @ axis, [0.0, 1.0, 0.0])
    assert np.allclose(turn_up(box, "z").extents, (1.0, 3.0, 2.0))
    assert np.allclose(turn_up(box, "-x").extents, (2.0, 1.0, 3.0))


def test_up_axis_of_mesh_files_and_its_errors(tmp_path: Path):
    path = tmp_path / "tall.stl"
    trimesh.creation.box(extents=(1.0, 1.0, 4.0)).export(path)
    (spec,) = resolve_shapes(str(path), up="z")
    mesh, _ = load_object_mesh(spec)
    assert spec.up == "z" and np.argmax(mesh.extents) == 1  # its long z axis now stands along y
    manifest = tmp_path / "m.csv"
    manifest.write_text(f"path,up\n{path},x\n{path},\n")
    assert [s.up for s in resolve_shapes(str(manifest), up="z")] == ["x", "z"]
    with pytest.raises(TactbenchError, match="--up-axis is for mesh files"):
        resolve_shapes("open-v1", up="z")
    with pytest.raises(TactbenchError, match="up axis 'w'"):
        ObjectSpec("a", "unknown", "an object", str(path), None, str(path), "w")
