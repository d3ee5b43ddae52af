"""The per-touch virtual camera (docs/dataset.md): an OpenCV pinhole ``camera_offset`` behind
the gel along sensor -z, looking along +z, fx = fy = camera_offset / pixel_size,
cx = cols / 2, cy = rows / 2."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from tactbench.errors import TactbenchError


@dataclass(frozen=True)
class VirtualCamera:
    """Pinhole model of the per-touch virtual camera (pixels, metres)."""

    rows: int
    cols: int
    fx: float
    fy: float
    cx: float
    cy: float
    offset: float  # metres behind the gel surface, along sensor -z
    pixel_size: float  # metres per pixel on the gel

    @classmethod
    def from_sensor(cls, sensor: dict[str, Any]) -> VirtualCamera:
        """From a SensorSpec.to_dict() (keys rows, cols, pixel_size, camera_offset)."""
        try:
            rows, cols = int(sensor["rows"]), int(sensor["cols"])
            pixel = float(sensor["pixel_size"])
            offset = float(sensor.get("camera_offset", 0.02))
        except (KeyError, TypeError, ValueError):
            raise TactbenchError(
                "the dataset has no usable sensor description (rows, cols, pixel_size); "
                "regenerate it with `tactbench generate`"
            ) from None
        f = offset / pixel
        return cls(rows, cols, f, f, cols / 2.0, rows / 2.0, offset, pixel)

    @property
    def K(self) -> np.ndarray:  # noqa: N802 - the usual name of the intrinsics matrix
        """3x3 intrinsics."""
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    def sensor_T_camera(self) -> np.ndarray:
        """4x4 pose of the camera in the sensor frame (a translation of -offset along z)."""
        t = np.eye(4)
        t[2, 3] = -self.offset
        return t

    def pixel_rays(self) -> np.ndarray:
        """(H, W, 3) camera-frame ray directions with z = 1 through the pixel centres."""
        u = (np.arange(self.cols) + 0.5 - self.cx) / self.fx
        v = (np.arange(self.rows) + 0.5 - self.cy) / self.fy
        uu, vv = np.meshgrid(u, v)
        return np.stack([uu, vv, np.ones_like(uu)], axis=-1)
