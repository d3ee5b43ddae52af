"""Tactile image files: read as RGB uint8 and checked against a sensor's image size, with one
error line each (press sets, no-contact frames, images to perceive)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from tactbench.errors import TactbenchError


def check_size(what: str, shape: tuple[int, ...], sensor_name: str, rows: int,
               cols: int) -> None:
    """TactbenchError unless ``shape`` is (rows, cols, 3): ``what`` names the frame."""
    if tuple(shape[:2]) != (rows, cols) or len(shape) != 3 or shape[2] != 3:
        got = f"{shape[1]}x{shape[0]} px" if len(shape) >= 2 else f"shape {shape}"
        raise TactbenchError(f"{what} is {got} but sensor {sensor_name} is {cols}x{rows}; "
                             "pick the matching --sensor or give frames of this sensor")


def read_rgb(path: str | Path, what: str = "image") -> np.ndarray:
    """An (H, W, 3) RGB uint8 image file (PNG or JPG); one line naming ``what`` if unreadable."""
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise TactbenchError(f"cannot read {what} {path}; give a PNG or JPG file")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def read_frame(path: str | Path, sensor_name: str, rows: int, cols: int,
               what: str = "image") -> np.ndarray:
    """``read_rgb`` checked against the sensor's (rows, cols)."""
    img = read_rgb(path, what)
    check_size(f"{what} {path}", img.shape, sensor_name, rows, cols)
    return img
