"""Simulated touches of a sphere (tiny 24x32 sensor over the GelSight Mini's 2.0 x 1.5 cm)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from tactbench.contact import ContactConfig, simulate_contacts
from tactbench.dataset import TouchSet
from tactbench.sensor.presets import SensorSpec

TINY = SensorSpec("tiny-mini", rows=24, cols=32, pixel_size=625e-6)
RADIUS = 0.06


def touches_of(mesh: trimesh.Trimesh, k: int, seed: int = 0) -> TouchSet:
    c = simulate_contacts(mesh, np.zeros(3), TINY, ContactConfig(touches=k), seed=seed)
    return TouchSet.from_contacts(c)


@pytest.fixture(scope="session")
def tiny_sensor() -> SensorSpec:
    return TINY


@pytest.fixture(scope="session")
def sphere_radius() -> float:
    return RADIUS


@pytest.fixture(scope="session")
def sphere() -> trimesh.Trimesh:
    return trimesh.creation.icosphere(4, radius=RADIUS)


@pytest.fixture(scope="session")
def sphere_touches(sphere) -> TouchSet:
    return touches_of(sphere, 20)
