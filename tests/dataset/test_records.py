"""Validation and helpers of TouchSet / ObjectRecord."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from tactbench.dataset import ObjectRecord, TouchSet


def _fields(ts: TouchSet) -> dict:
    return {f.name: getattr(ts, f.name) for f in dataclasses.fields(ts)
            if getattr(ts, f.name) is not None}


def test_dtypes_and_coercion(make_record):
    rec = make_record("a", k=3)
    ts = rec.touches
    assert len(ts) == 3 and ts.image_shape == (24, 32)
    want = {"rgb": np.uint8, "height": np.float32, "gel": np.float32, "depth": np.float32,
            "normal": np.float32, "mask": np.bool_, "pose": np.float64,
            "press_depth": np.float32, "contact_area": np.float32, "contact_point": np.float64,
            "no_contact": np.uint8}
    assert {k: v.dtype for k, v in _fields(ts).items()} == {k: np.dtype(v) for k, v in want.items()}
    f = _fields(ts)
    f["height"] = f["height"].astype(np.float64)  # float64 input is cast to the schema float32
    f["mask"] = f["mask"].astype(np.uint8)  # 0/1 integers become bool
    ts2 = TouchSet(**f)
    assert ts2.height.dtype == np.float32 and np.array_equal(ts2.height, ts.height)
    assert ts2.mask.dtype == np.bool_ and np.array_equal(ts2.mask, ts.mask)
    assert rec.vertices.dtype == np.float64 and rec.faces.dtype == np.int32


@pytest.mark.parametrize(
    ("field", "value", "fragment"),
    [
        ("height", np.zeros((3, 24, 31), np.float32), "has W=31 but earlier fields have W=32"),
        ("height", np.zeros((3, 24), np.float32), "TouchSet.height must have shape (K, H, W)"),
        ("pose", np.zeros((3, 3, 4)), "TouchSet.pose must have shape (K, 4, 4)"),
        ("press_depth", np.zeros(2, np.float32), "has K=2 but earlier fields have K=3"),
        ("rgb", np.zeros((3, 24, 32, 3), np.float32), "TouchSet.rgb must be uint8"),
        ("normal", np.zeros((3, 24, 32, 3), np.int16), "must be floating point"),
        ("mask", np.full((3, 24, 32), 2, np.uint8), "values other than 0/1"),
    ],
)
def test_touchset_rejects_wrong_arrays(make_record, field, value, fragment):
    f = _fields(make_record("a", k=3).touches)
    f[field] = value
    with pytest.raises(ValueError) as info:
        TouchSet(**f)
    assert fragment in str(info.value)


def test_object_record_validation(make_record):
    rec = make_record("a", k=2)
    base = {f.name: getattr(rec, f.name) for f in dataclasses.fields(rec)}
    cases = [
        ({"object_id": "a/b"}, "object_id 'a/b' must match"),
        ({"object_id": ""}, "object_id '' must match"),
        ({"scale": 0.0}, "scale must be finite and > 0"),
        ({"seed": -5}, "seed must be >= 0 or None"),
        ({"seed": 1.5}, "seed must be int or None"),
        ({"faces": np.array([[0, 1, 40]])}, "faces index 40 out of range for 40 vertices"),
        ({"faces": np.array([[0, -1, 2]])}, "values must lie in [0, 2^31)"),
        ({"vertices": np.zeros((40, 2))}, "vertices must have shape (V, 3)"),
        ({"touches": {"rgb": 1}}, "touches must be a TouchSet"),
        ({"warnings": "oops"}, "warnings must be a sequence of str"),
        ({"category": 3}, "category must be str"),
    ]
    for change, fragment in cases:
        with pytest.raises(ValueError) as info:
            ObjectRecord(**{**base, **change})
        assert fragment in str(info.value), change
    assert ObjectRecord(**{**base, "seed": -1}).seed is None
    assert ObjectRecord(**{**base, "seed": np.int64(7)}).seed == 7
    assert ObjectRecord(**{**base, "warnings": ["x"]}).warnings == ("x",)


def test_head(make_record):
    ts = make_record("a", k=5).touches
    for k in (0, 2, 5, 9):
        h = ts.head(k)
        assert len(h) == min(k, 5)
        for name, arr in _fields(h).items():
            full = getattr(ts, name)
            want = full if name == "no_contact" else full[:k]  # one frame, not per touch
            assert np.array_equal(arr, want) and arr.dtype == full.dtype
    with pytest.raises(ValueError):
        ts.head(-1)


def test_empty_touchset():
    ts = TouchSet.empty(24, 32)
    assert len(ts) == 0 and ts.image_shape == (24, 32)
    assert ts.rgb.shape == (0, 24, 32, 3) and ts.pose.shape == (0, 4, 4)


def test_mesh_world_scales_to_metres(make_record):
    rec = make_record("a")
    mesh = rec.mesh_world()
    assert np.allclose(mesh.vertices, rec.vertices * 0.2, rtol=0, atol=1e-15)
    assert np.array_equal(mesh.faces, rec.faces)
    assert np.allclose(mesh.bounds, 0.2 * np.array([rec.vertices.min(0), rec.vertices.max(0)]))


def test_settings_validation():
    from tactbench.dataset.schema import normalise_settings, settings_diff

    assert normalise_settings({"sensor": {"rows": np.int64(3)}, "x": (1, 2)}) == {
        "sensor": {"rows": 3}, "x": [1, 2]}
    for bad, fragment in [({}, "lack required keys ['sensor']"),
                          ({"sensor": {}, "format": "x"}, "reserved keys ['format']"),
                          ({"sensor": {"a": object()}}, "not JSON-serialisable")]:
        with pytest.raises(ValueError, match=re.escape(fragment)):
            normalise_settings(bad)
    assert settings_diff({"a": {"b": 1, "c": 2}, "d": 1}, {"a": {"b": 1.0, "c": 3}, "e": 1}) == [
        "a.c", "d", "e"]
    assert settings_diff({"a": True}, {"a": 1}) == ["a"]
    assert settings_diff({"a": [True]}, {"a": [1]}) == ["a"]
    nan = normalise_settings({"sensor": {}, "g": {"x": float("nan"), "y": [float("inf")]}})
    assert settings_diff(nan, normalise_settings({"sensor": {}, "g": {"x": float("nan"),
                                                                      "y": [float("inf")]}})) == []
