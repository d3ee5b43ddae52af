"""Write/read round trips, layout on disk, ordering, determinism and resume from a final file."""

from __future__ import annotations

import hashlib

import h5py
import numpy as np
import pytest

from tactbench import __version__
from tactbench.dataset import (
    FORMAT_NAME,
    SCHEMA_VERSION,
    DatasetWriter,
    open_dataset,
    ordered_ids,
)


def _write(path, records, attrs, order=None):
    with DatasetWriter(path, attrs) as w:
        for rec in records:
            w.write(rec)
        w.close(order)
    return path


def test_round_trip_every_array_and_attr(tmp_path, make_record, make_settings, same_record):
    recs = [make_record("b", k=3, seed=11), make_record("a", k=4), make_record("c", k=0)]
    attrs = make_settings()
    path = _write(tmp_path / "d.h5", recs, attrs)
    assert not (tmp_path / "d.h5.partial").exists() and not (tmp_path / "d.h5.tmp").exists()
    with open_dataset(path) as ds:
        assert ds.object_ids == ["a", "b", "c"] and len(ds) == 3 and "a" in ds
        assert ds.attrs["format"] == FORMAT_NAME and ds.attrs["schema_version"] == SCHEMA_VERSION
        assert ds.attrs["tactbench_version"] == __version__
        assert ds.attrs["created"].endswith("Z")
        assert ds.attrs["generator"] == attrs["generator"]
        assert ds.attrs["package_version"] == "0.1.0"
        assert ds.attrs["calibration"] == attrs["calibration"]
        assert ds.sensor == attrs["sensor"] and ds.sensor["rows"] == 24
        by_id = {r.object_id: r for r in recs}
        for rec in ds:
            same_record(rec, by_id[rec.object_id])
        assert ds.read("b").seed == 11 and ds.read("a").seed is None
        assert ds.read("c").n_touches == 0 and ds.read("c").touches.image_shape == (24, 32)


def test_read_first_touches_equals_head(tmp_path, make_record, make_settings, same_record):
    rec = make_record("a", k=5)
    path = _write(tmp_path / "d.h5", [rec], make_settings())
    with open_dataset(path) as ds:
        for k in (0, 1, 5):
            got = ds.read("a", touches=k)
            assert got.n_touches == k
            same_record(got, type(rec)(**{**rec.__dict__, "touches": rec.touches.head(k)}))
        assert ds.n_touches("a") == 5


def test_summary(tmp_path, make_record, make_settings):
    recs = [make_record("a", k=3), make_record("b", k=0)]
    path = _write(tmp_path / "d.h5", recs, make_settings())
    with open_dataset(path) as ds:
        rows = ds.summary()
    assert [r["object_id"] for r in rows] == ["a", "b"]
    a = rows[0]
    area = recs[0].touches.contact_area.astype(np.float64).mean() * 1e6
    press = recs[0].touches.press_depth.astype(np.float64).mean() * 1e3
    assert a["mean_contact_area_mm2"] == pytest.approx(area, rel=1e-12)
    assert a["mean_press_depth_mm"] == pytest.approx(press, rel=1e-12)
    assert (a["category"], a["n_touches"], a["n_vertices"], a["n_faces"]) == ("mug", 3, 40, 60)
    assert a["image_shape"] == [24, 32] and a["n_warnings"] == 1 and a["scale"] == 0.2
    assert np.isnan(rows[1]["mean_contact_area_mm2"]) and rows[1]["n_warnings"] == 0


def test_layout_readable_with_plain_h5py(tmp_path, make_record, make_settings):
    rec = make_record("a", k=3)
    path = _write(tmp_path / "d.h5", [rec], make_settings())
    with h5py.File(path, "r") as f:
        assert f.attrs["format"] == "tactbench-touches"
        g = f["objects/a"]
        assert g.attrs["n_touches"] == 3 and g.attrs["seed"] == -1
        assert g["mesh/vertices"].dtype == np.float64 and g["mesh/faces"].dtype == np.int32
        for name, shape in [("rgb", (3, 24, 32, 3)), ("height", (3, 24, 32)),
                            ("normal", (3, 24, 32, 3)), ("mask", (3, 24, 32))]:
            ds = g["touches"][name]
            assert ds.shape == shape and ds.chunks == (1, *shape[1:]), name
            assert ds.compression == "gzip" and ds.compression_opts == 4 and ds.shuffle, name
        assert g["touches/mask"].dtype == np.uint8
        assert np.array_equal(g["touches/mask"][()], rec.touches.mask.astype(np.uint8))
        assert g["touches/height"].attrs["units"] == "m"
        assert g["touches/pose"].attrs["frame"] == "world_T_sensor"
        assert g["touches/pose"].chunks is None and g["touches/pose"].dtype == np.float64


def test_order(tmp_path, make_record, make_settings):
    assert ordered_ids({"a", "b", "c", "d"}, ["c", "x", "a"]) == ["c", "a", "b", "d"]
    assert ordered_ids({"b", "a"}, None) == ["a", "b"]
    recs = [make_record(i, k=1) for i in ("m1", "m0", "z", "a")]
    path = _write(tmp_path / "d.h5", recs, make_settings(), order=["z", "m1", "m0"])
    with open_dataset(path) as ds:
        assert ds.object_ids == ["z", "m1", "m0", "a"]
    with h5py.File(path, "r") as f:  # plain h5py sees the same order
        assert list(f["objects"]) == ["z", "m1", "m0", "a"]


def test_deterministic_arrays_and_bytes(tmp_path, make_record, make_settings, monkeypatch):
    recs = [make_record(i, k=3) for i in ("a", "b")]
    p1 = _write(tmp_path / "1.h5", recs, make_settings())
    p2 = _write(tmp_path / "2.h5", list(reversed(recs)), make_settings())  # write order differs
    with open_dataset(p1) as d1, open_dataset(p2) as d2:
        assert d1.object_ids == d2.object_ids
        for oid in d1.object_ids:
            a, b = d1.read(oid), d2.read(oid)
            for name in a.touches.__dataclass_fields__:
                assert np.array_equal(getattr(a.touches, name), getattr(b.touches, name))
    # With a fixed creation time (SOURCE_DATE_EPOCH) the files are byte-identical.
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    p3 = _write(tmp_path / "3.h5", recs, make_settings())
    p4 = _write(tmp_path / "4.h5", list(reversed(recs)), make_settings())
    with open_dataset(p3) as d3:
        assert d3.attrs["created"] == "2023-11-14T22:13:20Z"
    digest = [hashlib.sha256(p.read_bytes()).hexdigest() for p in (p3, p4)]
    assert digest[0] == digest[1]


def test_resume_from_final_file(tmp_path, make_record, make_settings, same_record):
    path = _write(tmp_path / "d.h5", [make_record("a"), make_record("b")], make_settings())
    with open_dataset(path) as ds:
        created = ds.attrs["created"]
    before = path.read_bytes()
    with DatasetWriter(path, make_settings()) as w:  # nothing new: file left untouched
        assert w.done_ids() == {"a", "b"}
    assert path.read_bytes() == before
    with DatasetWriter(path, make_settings()) as w:
        assert w.done_ids() == {"a", "b"}
        w.write(make_record("c", k=2))
        assert w.done_ids() == {"a", "b", "c"}
    with open_dataset(path) as ds:
        assert ds.object_ids == ["a", "b", "c"] and ds.attrs["created"] == created
        for oid, k in (("a", 3), ("b", 3), ("c", 2)):
            same_record(ds.read(oid), make_record(oid, k=k))
    assert not (tmp_path / "d.h5.partial").exists()


def test_write_checks_sensor_image_size(tmp_path, make_record, make_settings):
    with DatasetWriter(tmp_path / "d.h5", make_settings()) as w:
        with pytest.raises(ValueError, match="sensor is 24x32"):
            w.write(make_record("a", rows=20, cols=32))
        assert w.done_ids() == set()


def test_parts_from_worker_processes(tmp_path, make_record, make_settings, same_record):
    mp = pytest.importorskip("multiprocessing")
    if "fork" not in mp.get_all_start_methods():
        pytest.skip("needs the fork start method")
    from tactbench.dataset import write_part

    ctx = mp.get_context("fork")
    path = tmp_path / "d.h5"
    ids = [f"o{i}" for i in range(6)]
    with DatasetWriter(path, make_settings()) as w:
        procs = [ctx.Process(target=lambda mine: [write_part(w.partial_dir, make_record(i))
                                                  for i in mine], args=(ids[j::2],))
                 for j in range(2)]
        for p in procs:
            p.start()
        for p in procs:
            p.join(timeout=60)
        assert [p.exitcode for p in procs] == [0, 0]
        w.close(order=list(reversed(ids)))
    with open_dataset(path) as ds:
        assert ds.object_ids == list(reversed(ids))
        for oid in ids:
            same_record(ds.read(oid), make_record(oid))


def test_approach_starts_round_trip_and_count_in_the_digest(tmp_path, make_record,
                                                            make_settings):
    from dataclasses import replace

    from tactbench.dataset.digest import object_digest

    rec = make_record("a", k=4)
    starts = np.arange(12, dtype=np.float64).reshape(4, 3) * 0.01
    active = replace(rec, touches=replace(rec.touches, approach_start=starts))
    assert object_digest(active) != object_digest(rec)
    path = _write(tmp_path / "d.h5", [active, make_record("b", k=2)], make_settings())
    with open_dataset(path) as ds:
        got = ds.read("a")
        assert np.array_equal(got.touches.approach_start, starts)
        assert np.array_equal(ds.read("a", 2).touches.approach_start, starts[:2])
        assert ds.read("b").touches.approach_start is None  # optional: generate stores none
        assert ds.stored_digest("a") == object_digest(active)
    with pytest.raises(ValueError, match="approach_start"):
        replace(rec.touches, approach_start=starts[:3])
