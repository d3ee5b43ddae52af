"""Object sets, the --shapes resolver and loading of user mesh files."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import trimesh

from tactbench.errors import TactbenchError
from tactbench.shapes import (
    CATEGORIES,
    ObjectSpec,
    ShapeWarning,
    load_object_mesh,
    make_shape,
    object_set,
    resolve_shapes,
    train_seeds,
)
from tactbench.shapes.normalize import VERTEX_STEP

SAFE = re.compile(r"[A-Za-z0-9_-]+")


def write_box(path: Path, extents=(1.0, 2.0, 3.0), shift=(5.0, 0.0, 0.0)) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    mesh = trimesh.creation.box(extents=extents)
    mesh.apply_translation(shift)
    mesh.export(path)
    return path


# ------------------------------------------------------------------ named sets


def test_named_sets_are_fixed():
    ci, bench = object_set("ci"), object_set("bench-v1")
    assert len(ci) == 6 and len(bench) == 60
    assert [s.object_id for s in ci] == [f"{c}-0000" for c in CATEGORIES]
    assert [s.object_id for s in bench] == [f"{c}-{i:04d}" for c in CATEGORIES for i in range(10)]
    assert set(ci) <= set(bench)
    for spec in bench:
        assert spec.source == "procedural" and spec.path is None
        assert spec.prompt == f"a {spec.category}"
        assert spec.object_id == f"{spec.category}-{spec.seed:04d}"


def test_train_and_benchmark_seeds_never_overlap():
    train = train_seeds()
    assert train == range(10000, 20000)
    bench = {s.seed for s in object_set("bench-v1")} | {s.seed for s in object_set("ci")}
    assert not bench & set(train)
    largest = resolve_shapes("bottle", per_category=10000)
    assert max(s.seed for s in largest) == 9999
    with pytest.raises(TactbenchError, match="training seeds"):
        resolve_shapes("bottle", per_category=10001)


def test_unknown_set_name():
    with pytest.raises(TactbenchError, match="ci, bench-v1"):
        object_set("bench-v9")


def test_resolve_named_and_categories():
    assert resolve_shapes("ci") == object_set("ci")
    short = resolve_shapes("bench-v1", per_category=2)
    assert [s.object_id for s in short] == [f"{c}-{i:04d}" for c in CATEGORIES for i in range(2)]
    specs = resolve_shapes("bottle,mug")
    assert [s.object_id for s in specs] == [f"bottle-{i:04d}" for i in range(10)] + [
        f"mug-{i:04d}" for i in range(10)
    ]
    assert [s.object_id for s in resolve_shapes(" Mug , bowl", per_category=3)] == [
        "mug-0000",
        "mug-0001",
        "mug-0002",
        "bowl-0000",
        "bowl-0001",
        "bowl-0002",
    ]
    with pytest.raises(TactbenchError, match="positive integer"):
        resolve_shapes("mug", per_category=0)


@pytest.mark.parametrize("arg", ["mugs", "bottle,kettle", "Cups"])
def test_unknown_category_lists_valid_ones(arg):
    with pytest.raises(TactbenchError) as info:
        resolve_shapes(arg)
    text = str(info.value)
    assert "bottle, bowl, camera, guitar, jar, mug" in text and "\n" not in text


def test_missing_path():
    with pytest.raises(TactbenchError, match="does not exist"):
        resolve_shapes("/no/such/folder")


# ------------------------------------------------------------------ folders


def test_folder_with_obj_and_stl(tmp_path):
    write_box(tmp_path / "meshes" / "Box A.obj")
    write_box(tmp_path / "meshes" / "mug" / "cup.stl")
    (tmp_path / "meshes" / "notes.txt").write_text("not a mesh")
    specs = resolve_shapes(str(tmp_path / "meshes"))
    assert [(s.object_id, s.category, s.prompt) for s in specs] == [
        ("Box_A", "unknown", "an object"),
        ("cup", "mug", "a mug"),
    ]
    for spec in specs:
        assert Path(spec.path).is_absolute() and spec.source == spec.path and spec.seed is None
        mesh, warnings = load_object_mesh(spec)
        assert warnings == []
        lo, hi = mesh.bounds
        np.testing.assert_allclose((lo + hi) / 2, 0.0, atol=VERTEX_STEP)
        assert abs(np.linalg.norm(hi - lo) - 1.0) < 4 * VERTEX_STEP
        np.testing.assert_allclose(mesh.extents, np.array([1, 2, 3]) / np.sqrt(14), atol=1e-6)


def test_duplicate_stems_get_unique_ids(tmp_path):
    write_box(tmp_path / "a" / "x.obj")
    write_box(tmp_path / "b" / "x.obj")
    write_box(tmp_path / "c" / "x-2.ply")
    ids = [s.object_id for s in resolve_shapes(str(tmp_path))]
    assert len(set(ids)) == 3 and all(SAFE.fullmatch(i) for i in ids)
    assert ids[0] == "x"


def test_fake_shapenet_layout(tmp_path):
    root = tmp_path / "ShapeNetCore.v2"
    write_box(root / "03797390" / "1a2b3c" / "models" / "model_normalized.obj")
    write_box(root / "03797390" / "4d5e6f" / "models" / "model_normalized.obj")
    write_box(root / "02876657" / "b0771e" / "models" / "model_normalized.obj")
    write_box(root / "04379243" / "table1" / "models" / "model_normalized.obj")
    with pytest.warns(ShapeWarning, match="04379243"):
        specs = resolve_shapes(str(root))
    assert [(s.object_id, s.category, s.prompt) for s in specs] == [
        ("02876657-b0771e", "bottle", "a bottle"),
        ("03797390-1a2b3c", "mug", "a mug"),
        ("03797390-4d5e6f", "mug", "a mug"),
    ]
    with pytest.warns(ShapeWarning):
        assert len(resolve_shapes(str(root), per_category=1)) == 2
    # a single synset folder works too
    assert [s.object_id for s in resolve_shapes(str(root / "03797390"))] == [
        "03797390-1a2b3c",
        "03797390-4d5e6f",
    ]


def test_only_unknown_synsets_is_an_error(tmp_path):
    write_box(tmp_path / "04379243" / "t" / "models" / "model_normalized.obj")
    with pytest.warns(ShapeWarning), pytest.raises(TactbenchError, match="known ShapeNet"):
        resolve_shapes(str(tmp_path))


def test_empty_folder_is_an_error(tmp_path):
    with pytest.raises(TactbenchError, match="no mesh files"):
        resolve_shapes(str(tmp_path))
    (tmp_path / "readme.md").write_text("hi")
    with pytest.raises(TactbenchError, match="no mesh files"):
        resolve_shapes(str(tmp_path))


def test_single_mesh_file(tmp_path):
    path = write_box(tmp_path / "jar" / "honey.off")
    assert resolve_shapes(str(path)) == [
        ObjectSpec("honey", "jar", "a jar", str(path.resolve()), None, str(path.resolve()))
    ]


# ------------------------------------------------------------------ manifests


def test_csv_manifest(tmp_path):
    write_box(tmp_path / "data" / "a.obj")
    write_box(tmp_path / "data" / "b.stl")
    manifest = tmp_path / "list.csv"
    manifest.write_text(
        f"path,category,prompt\ndata/a.obj,Mug,a red mug\n\n{tmp_path / 'data' / 'b.stl'},,\n"
    )
    specs = resolve_shapes(str(manifest))
    assert [(s.object_id, s.category, s.prompt) for s in specs] == [
        ("a", "mug", "a red mug"),
        ("b", "unknown", "an object"),
    ]
    assert specs[0].path == str((tmp_path / "data" / "a.obj").resolve())


def test_json_manifest(tmp_path):
    write_box(tmp_path / "m" / "one.ply")
    write_box(tmp_path / "m" / "two.obj")
    rows = [
        {"path": "m/one.ply", "category": "bowl"},
        {"path": "m/two.obj", "category": "teapot", "object_id": "my/teapot"},
    ]
    (tmp_path / "objs.json").write_text(json.dumps(rows))
    specs = resolve_shapes(str(tmp_path / "objs.json"))
    assert [(s.object_id, s.category, s.prompt) for s in specs] == [
        ("one", "bowl", "a bowl"),
        ("my_teapot", "teapot", "a teapot"),
    ]
    (tmp_path / "wrapped.json").write_text(json.dumps({"objects": rows[:1]}))
    assert len(resolve_shapes(str(tmp_path / "wrapped.json"))) == 1


@pytest.mark.parametrize(
    "name, text, message",
    [
        ("bad.csv", "file,category\na.obj,mug\n", "no 'path' column"),
        ("gone.csv", "path,category\nmissing.obj,mug\n", "does not exist"),
        ("empty.csv", "path,category\n", "lists no objects"),
        ("bad.json", "{not json", "not valid JSON"),
        ("shape.json", '{"path": "a.obj"}', "list of objects"),
        ("nopath.json", '[{"category": "mug"}]', "has no path"),
    ],
)
def test_bad_manifests(tmp_path, name, text, message):
    (tmp_path / name).write_text(text)
    with pytest.raises(TactbenchError, match=message):
        resolve_shapes(str(tmp_path / name))


# ------------------------------------------------------------------ loading


def _file_spec(path: Path) -> ObjectSpec:
    return resolve_shapes(str(path))[0]


def test_load_procedural_spec():
    spec = object_set("ci")[5]
    mesh, warnings = load_object_mesh(spec)
    assert warnings == [] and np.array_equal(mesh.vertices, make_shape("mug", 0).vertices)


def test_load_empty_file(tmp_path):
    path = tmp_path / "empty.obj"
    path.write_text("")
    with pytest.raises(TactbenchError, match="no vertices"):
        load_object_mesh(_file_spec(path))


def test_load_vertices_without_faces(tmp_path):
    path = tmp_path / "points.obj"  # was called "no vertices"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    with pytest.raises(TactbenchError, match="has 3 vertices but no faces"):
        load_object_mesh(_file_spec(path))


def test_load_a_mesh_of_absurd_size(tmp_path):
    path = tmp_path / "huge.obj"  # was refused for "zero surface area"
    path.write_text("v 0 0 0\nv 1e30 0 0\nv 0 1e30 0\nv 0 0 1e30\nf 1 3 2\nf 1 2 4\n"
                    "f 1 4 3\nf 2 3 4\n")
    with pytest.raises(TactbenchError, match=r"1.73e\+30 units across, beyond any length unit"):
        load_object_mesh(_file_spec(path))
    path.write_text(path.read_text().replace("1e30", "1e3"))
    mesh, _ = load_object_mesh(_file_spec(path))  # millimetres load as before
    assert mesh.area > 0


def test_load_nan_vertex(tmp_path):
    path = tmp_path / "nan.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n")
    with pytest.raises(TactbenchError, match="non-finite"):
        load_object_mesh(_file_spec(path))


def test_load_zero_area(tmp_path):
    path = tmp_path / "flat.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n")
    with pytest.raises(TactbenchError, match="zero surface area"):
        load_object_mesh(_file_spec(path))


def test_load_garbage_file(tmp_path):
    path = tmp_path / "junk.ply"
    path.write_text("hello, I am not a ply file\n")
    with pytest.raises(TactbenchError, match=r"cannot read mesh file .*junk\.ply: ") as info:
        load_object_mesh(_file_spec(path))
    assert "\n" not in str(info.value)


def test_load_open_mesh_warns(tmp_path):
    box = trimesh.creation.box()
    open_box = trimesh.Trimesh(vertices=box.vertices, faces=box.faces[2:], process=False)
    path = tmp_path / "open.stl"
    open_box.export(path)
    mesh, warnings = load_object_mesh(_file_spec(path))
    assert any("not watertight" in w for w in warnings)
    assert abs(np.linalg.norm(mesh.extents) - 1.0) < 4 * VERTEX_STEP


def test_load_glb_scene_is_concatenated(tmp_path):
    a = trimesh.creation.box()
    b = trimesh.creation.icosphere()
    b.apply_translation([3.0, 0.0, 0.0])
    path = tmp_path / "scene.glb"
    trimesh.Scene([a, b]).export(path)
    mesh, warnings = load_object_mesh(_file_spec(path))
    assert len(mesh.faces) == len(a.faces) + len(b.faces)
    assert any("2 disconnected parts" in w for w in warnings)
    # x spans the box's -0.5 and the sphere's 3 + 1: 4.5 before normalising
    span = np.array([4.5, 2.0, 2.0])
    np.testing.assert_allclose(mesh.extents, span / np.linalg.norm(span), atol=1e-6)


def test_category_lists_from_a_first_seed():
    specs = resolve_shapes("airplane,mug", per_category=2, first_seed=10000)
    assert [s.object_id for s in specs] == ["airplane-10000", "airplane-10001", "mug-10000",
                                            "mug-10001"]
    assert specs[0].prompt == "an airplane" and specs[0].seed == 10000
    assert all(s in train_seeds() for s in (x.seed for x in specs))
    with pytest.raises(TactbenchError, match="would reach the training seeds"):
        resolve_shapes("mug", per_category=5, first_seed=9998)
    with pytest.raises(TactbenchError, match="whole number >= 0"):
        resolve_shapes("mug", first_seed=-1)
