"""Sensors: the geometry of a GelSight-type sensor, as a preset or a user's JSON sensor file.

A sensor file describes one sensor::

    {"name": "my-mini", "rows": 240, "cols": 320, "pixel_size": "0.0593mm",
     "camera_offset": "20mm", "gel": "dome", "dome_height": "1.4mm"}

``name``, ``rows``, ``cols`` and ``pixel_size`` are required; lengths are metres (a number) or a
string with a unit (m, cm, mm, um). ``camera_offset`` (default 20 mm) places the virtual camera
behind the gel; ``gel`` is ``flat`` (default) or ``dome`` with its ``dome_height`` (centre to
footprint corners). ``--sensor`` takes a preset name or such a file everywhere.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from tactbench.errors import TactbenchError
from tactbench.units import parse_length

GELS = ("flat", "dome")
DEFAULT_DOME_HEIGHT = 1.4e-3  # metres, the contact stage's default dome
_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]{0,63}$")


@dataclass(frozen=True)
class SensorSpec:
    """Geometry of a vision-based tactile sensor.

    Attributes:
        name: preset or sensor-file name (names the calibration and perception assets).
        rows: image height in pixels (sensor y axis).
        cols: image width in pixels (sensor x axis).
        pixel_size: edge of one pixel on the gel, metres.
        camera_offset: distance of the virtual pinhole camera behind the gel, metres.
        gel: undeformed gel surface, ``flat`` or ``dome``.
        dome_height: cap height of a domed gel, metres (ignored for a flat gel).
    """

    name: str
    rows: int
    cols: int
    pixel_size: float
    camera_offset: float = 0.02
    gel: str = "flat"
    dome_height: float = DEFAULT_DOME_HEIGHT

    @property
    def width(self) -> float:
        """Sensing-area width (x, columns), metres."""
        return self.cols * self.pixel_size

    @property
    def height(self) -> float:
        """Sensing-area height (y, rows), metres."""
        return self.rows * self.pixel_size

    @property
    def focal(self) -> float:
        """Virtual-camera focal length in pixels so that the gel fills the image."""
        return self.camera_offset / self.pixel_size

    def intrinsics(self) -> list[list[float]]:
        """3x3 OpenCV intrinsics of the virtual camera (fx = fy, principal point at centre)."""
        f = self.focal
        return [[f, 0.0, self.cols / 2.0], [0.0, f, self.rows / 2.0], [0.0, 0.0, 1.0]]

    def to_dict(self) -> dict:
        return asdict(self)


SENSORS: dict[str, SensorSpec] = {
    # GelSight Mini: 320x240 image over 2.0 x 1.5 cm -> 62.5 um per pixel; fx = 320.
    "gelsight-mini": SensorSpec("gelsight-mini", rows=240, cols=320, pixel_size=62.5e-6),
    # Taxim's GelSight R1.5 (640x480 at 0.0295 mm per pixel, about 18.9 x 14.2 mm).
    "gelsight-r1.5": SensorSpec("gelsight-r1.5", rows=480, cols=640, pixel_size=29.5e-6),
    # DIGIT as in TACTO/Taxim (240 wide x 320 tall portrait image, about 19 mm tall).
    "digit": SensorSpec("digit", rows=320, cols=240, pixel_size=58.8e-6),
}


def _length(value: Any, key: str, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise TactbenchError(f"{where}: {key} must be a length (a number in metres or a string "
                             f"such as \"0.06mm\"), got {value!r}")
    metres = float(value) if not isinstance(value, str) else parse_length(value, f"{where} {key}")
    if not (math.isfinite(metres) and metres > 0):
        raise TactbenchError(f"{where}: {key} must be a positive length, got {value!r}")
    return metres


def _pixels(value: Any, key: str, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 16 <= value <= 8192:
        raise TactbenchError(f"{where}: {key} must be a whole number of pixels in 16-8192, "
                             f"got {value!r}")
    return value


def sensor_from_dict(data: Any, where: str = "sensor file") -> SensorSpec:
    """A SensorSpec from a sensor file's content; one-line TactbenchError naming the field."""
    if not isinstance(data, dict):
        raise TactbenchError(f"{where} must hold a JSON object with name, rows, cols, "
                             "pixel_size")
    missing = [k for k in ("name", "rows", "cols", "pixel_size") if k not in data]
    if missing:
        raise TactbenchError(f"{where} lacks {', '.join(missing)}; a sensor file needs name, "
                             "rows, cols and pixel_size")
    known = set(SensorSpec.__dataclass_fields__)
    unknown = sorted(set(data) - known)
    if unknown:
        raise TactbenchError(f"{where} has unknown field(s) {', '.join(unknown)}; allowed: "
                             f"{', '.join(sorted(known))}")
    name = data["name"]
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise TactbenchError(f"{where}: name {name!r} must be 1-64 letters, digits, '.', '_', "
                             "'+' or '-'")
    gel = data.get("gel", "flat")
    if gel not in GELS:
        raise TactbenchError(f"{where}: gel {gel!r} must be one of {', '.join(GELS)}")
    spec = SensorSpec(
        name=name, rows=_pixels(data["rows"], "rows", where),
        cols=_pixels(data["cols"], "cols", where),
        pixel_size=_length(data["pixel_size"], "pixel_size", where),
        camera_offset=_length(data.get("camera_offset", 0.02), "camera_offset", where),
        gel=gel, dome_height=_length(data.get("dome_height", DEFAULT_DOME_HEIGHT), "dome_height",
                                     where))
    if not 1e-6 <= spec.pixel_size <= 1e-3:
        raise TactbenchError(f"{where}: pixel_size {spec.pixel_size:g} m is outside 1 um-1 mm; "
                             "GelSight-type sensors have 20-100 um pixels (write e.g. \"0.06mm\")")
    if spec.dome_height >= 0.5 * min(spec.width, spec.height):
        raise TactbenchError(f"{where}: dome_height {spec.dome_height:g} m is too high for a "
                             f"{spec.width * 1e3:.1f} x {spec.height * 1e3:.1f} mm gel")
    return spec


def load_sensor_file(path: str | Path) -> SensorSpec:
    """Read and validate a JSON sensor file (see the module docstring)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise TactbenchError(f"sensor file {path} does not exist; give a preset "
                             f"({', '.join(SENSORS)}) or a JSON sensor file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise TactbenchError(f"sensor file {path} is not readable JSON ({type(err).__name__}); "
                             "write {\"name\", \"rows\", \"cols\", \"pixel_size\"}") from None
    return sensor_from_dict(data, f"sensor file {path}")


def get_sensor(name: str | SensorSpec) -> SensorSpec:
    """A preset by name, or a sensor file (a path ending in .json); a SensorSpec passes through.

    Raises TactbenchError naming the valid presets.
    """
    if isinstance(name, SensorSpec):
        return name
    if name in SENSORS:
        return SENSORS[name]
    if str(name).endswith(".json") or Path(str(name)).is_file():
        return load_sensor_file(name)
    raise TactbenchError(
        f"unknown sensor {name!r}; choose one of: {', '.join(SENSORS)}, or give a JSON sensor file"
    )
