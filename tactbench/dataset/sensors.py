"""The sensor description a dataset stores (``SensorSpec.to_dict()``), from a preset name or a
JSON sensor file: what readers of the schema (``reconstruct``) resolve ``--sensor`` with."""

from __future__ import annotations

from typing import Any

from tactbench.sensor.presets import get_sensor


def sensor_description(name: str) -> dict[str, Any]:
    """The stored description of preset ``name`` or of the sensor file at ``name``."""
    return get_sensor(name).to_dict()
