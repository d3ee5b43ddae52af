"""Synthetic ball presses of the GelSight Mini (the simulator's optics) and an MLP fitted to
them, shared by the perception tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from reconstruct.perception.train_mlp import train_mlp_poisson
from tactbench.dataset import DatasetWriter
from tactbench.dataset.presses import press_set_record, synthetic_press_set
from tactbench.sensor.calibration import load_calibration
from tactbench.sensor.fit_report import Ball
from tactbench.sensor.presets import get_sensor

SENSOR = get_sensor("gelsight-mini")


def write_presses(path: Path, n: int, seed: int) -> Path:
    presses, gels = synthetic_press_set(SENSOR, load_calibration("default", SENSOR), n, seed)
    record = press_set_record(presses, Ball(2e-3, SENSOR), gels)
    with DatasetWriter(path, {"sensor": SENSOR.to_dict()}) as writer:
        writer.write(record)
    return path


@pytest.fixture(scope="session")
def presses(tmp_path_factory) -> tuple[Path, Path]:
    """(training presses, held-out presses) dataset files."""
    folder = tmp_path_factory.mktemp("presses")
    return write_presses(folder / "train.h5", 24, 0), write_presses(folder / "test.h5", 6, 1)


@pytest.fixture(scope="session")
def mlp_weights(presses, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("mlp") / "mlp-poisson.pt"
    train_mlp_poisson([presses[0]], out, per_touch=1000, steps=800)
    return out
