"""Synthetic, seeded ObjectRecords for the dataset tests (small 24x32 images)."""

from __future__ import annotations

import zlib

import numpy as np
import pytest

from tactbench.dataset import ObjectRecord, TouchSet
from tactbench.sensor.presets import SensorSpec

ROWS, COLS = 24, 32
TINY_SENSOR = SensorSpec("tiny", rows=ROWS, cols=COLS, pixel_size=62.5e-6)


def synth_record(object_id: str, k: int = 3, rows: int = ROWS, cols: int = COLS,
                 seed: int | None = None) -> ObjectRecord:
    """A record of random arrays; the same (object_id, k, rows, cols) gives the same arrays."""
    rng = np.random.default_rng(zlib.crc32(f"{object_id}/{k}/{rows}/{cols}".encode()))
    normal = rng.normal(size=(k, rows, cols, 3)).astype(np.float32)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    pose = np.tile(np.eye(4), (k, 1, 1))
    for i in range(k):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        pose[i, :3, :3] = q * np.sign(np.linalg.det(q))
        pose[i, :3, 3] = rng.normal(scale=0.1, size=3)
    height = rng.uniform(0, 1e-3, size=(k, rows, cols)).astype(np.float32)
    touches = TouchSet(
        rgb=rng.integers(0, 256, size=(k, rows, cols, 3), dtype=np.uint8),
        height=height,
        gel=(height + rng.uniform(0, 1e-4, size=height.shape)).astype(np.float32),
        depth=(0.02 - height).astype(np.float32),
        normal=normal,
        mask=rng.random((k, rows, cols)) < 0.3,
        pose=pose,
        press_depth=rng.uniform(5e-4, 2e-3, size=k).astype(np.float32),
        contact_area=rng.uniform(1e-6, 2e-5, size=k).astype(np.float32),
        contact_point=rng.normal(scale=0.1, size=(k, 3)),
        no_contact=rng.integers(90, 110, size=(rows, cols, 3), dtype=np.uint8),
    )
    verts = rng.uniform(-0.5, 0.5, size=(40, 3))
    faces = rng.integers(0, 40, size=(60, 3)).astype(np.int32)
    return ObjectRecord(
        object_id=object_id, category="mug", prompt="a mug", source=f"procedural:{object_id}",
        seed=seed, scale=0.2, vertices=verts, faces=faces, touches=touches,
        warnings=("only 3 of 20 touches had contact",) if k == 3 else (),
    )


def settings(**generator) -> dict:
    """Root attrs for a DatasetWriter with the tiny sensor (keys as tactbench generate uses)."""
    return {
        "package_version": "0.1.0",
        "sensor": TINY_SENSOR.to_dict(),
        "generator": {"touches": 3, "press_depth": 1e-3, "seed": 0, **generator},
        "calibration": {"kind": "synthetic", "bins": 125},
    }


def assert_same_record(a: ObjectRecord, b: ObjectRecord) -> None:
    """Every array identical (values, dtype, shape) and every attribute equal."""
    for name in ("object_id", "category", "prompt", "source", "seed", "scale", "warnings"):
        assert getattr(a, name) == getattr(b, name), name
    for name in ("vertices", "faces"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and np.array_equal(x, y), name
    for name in a.touches.__dataclass_fields__:
        x, y = getattr(a.touches, name), getattr(b.touches, name)
        if x is None or y is None:
            assert x is None and y is None, name
            continue
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert np.array_equal(x, y), name


@pytest.fixture
def make_record():
    return synth_record


@pytest.fixture
def make_settings():
    return settings


@pytest.fixture
def same_record():
    return assert_same_record
