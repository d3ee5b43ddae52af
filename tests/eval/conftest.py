"""A tiny real dataset (simulated touches of trimesh primitives) for the harness tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from tactbench.contact import ContactConfig, simulate_contacts
from tactbench.dataset import DatasetWriter, ObjectRecord, TouchSet
from tactbench.sensor.presets import SensorSpec

# 2.0 x 1.5 cm like the GelSight Mini, at 1/10 of its resolution to keep tests fast.
TINY = SensorSpec("tiny-mini", rows=24, cols=32, pixel_size=625e-6)
SCALE = 0.2


def normalised(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Bounding-box centred, diagonal 1."""
    lo, hi = mesh.bounds
    v = (mesh.vertices - (lo + hi) / 2) / np.linalg.norm(hi - lo)
    return trimesh.Trimesh(v, mesh.faces, process=False)


SHAPES = {
    "sphere_000": ("sphere", lambda: trimesh.creation.icosphere(3)),
    "sphere_001": ("sphere", lambda: trimesh.creation.icosphere(3).apply_scale([1.0, 0.7, 1.0])),
    "box_000": ("box", lambda: trimesh.creation.box([1.0, 0.6, 0.8])),
}


def make_record(object_id: str, touches: int = 8, seed: int = 0) -> ObjectRecord:
    category, build = SHAPES[object_id]
    norm = normalised(build())
    world = trimesh.Trimesh(norm.vertices * SCALE, norm.faces, process=False)
    c = simulate_contacts(world, np.zeros(3), TINY, ContactConfig(touches=touches), seed=seed)
    ts = TouchSet.from_contacts(c)
    return ObjectRecord(object_id=object_id, category=category, prompt=f"a {category}",
                        source=f"trimesh:{object_id}", seed=seed, scale=SCALE,
                        vertices=norm.vertices, faces=norm.faces, touches=ts)


def write_dataset(path: Path, ids: list[str], touches: int = 8) -> Path:
    attrs = {"sensor": TINY.to_dict(), "config": {"touches": touches, "seed": 0},
             "calibration": {"kind": "none"}}
    with DatasetWriter(path, attrs) as w:
        for oid in ids:
            w.write(make_record(oid, touches))
    return path


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_dataset(tmp_path_factory.mktemp("data") / "tiny.h5", list(SHAPES))
