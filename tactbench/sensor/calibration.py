"""Example-based (Taxim-style) calibration tables: loading, saving, resolution changes.

A table maps a gel-surface slope bin ``(i, j)`` (gradient magnitude, gradient direction) and a
pixel position to the colour change against the no-contact frame::

    I_c(x, y) = w[i, j, c] . [x^2, y^2, x*y, x, y, 1]

with ``x`` the raw pixel column and ``y`` the raw pixel row at ``rows x cols`` and ``c`` the RGB
channel. The rendered image is ``background + I`` (see :mod:`tactbench.sensor.optics`).
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from tactbench.assets import assets_dir
from tactbench.errors import TactbenchError
from tactbench.sensor.presets import SensorSpec
from tactbench.sensor.shadow_table import ShadowTable, shadow_table_from_arrays

# Taxim's published tables carry no image size; its code renders them at 480 x 640.
TAXIM_SHAPE = (480, 640)
# Taxim tables carry no no-contact frame either: they get a flat mid-grey background.
TAXIM_FLAT_BACKGROUND = (128.0, 128.0, 128.0)

_OWN_KEYS = {"coeffs", "bins", "rows", "cols", "background", "sensor", "meta"}
SHADOW_KEYS = ("shadow_values", "shadow_directions")  # optional: the table's measured shadows
_TAXIM_KEYS = {"bins", "grad_r", "grad_g", "grad_b"}


@dataclass(frozen=True, eq=False)
class CalibrationTable:
    """A polynomial lookup table for one sensor at one image size.

    Attributes:
        bins: number of bins along gradient magnitude [0, pi/2] and direction [-pi, pi].
        coeffs: (bins, bins, 3, 6) float32 coefficients in RGB channel order for the basis
            [x^2, y^2, xy, x, y, 1] of raw pixel column x and row y, in grey levels.
        rows, cols: image size the coefficients apply to.
        background: (rows, cols, 3) float32 no-contact frame, RGB, grey levels in [0, 255].
        sensor: sensor preset name.
        meta: provenance and fit statistics (JSON-serialisable, flat).
        shadows: the sensor's measured shadows (Taxim's shadow table), rendered with every
            image of this table; None: none (``OpticsConfig.shadows`` may add modelled ones).
    """

    bins: int
    coeffs: np.ndarray
    rows: int
    cols: int
    background: np.ndarray
    sensor: str
    meta: dict = field(default_factory=dict)
    shadows: ShadowTable | None = None

    def __post_init__(self) -> None:
        coeffs = np.ascontiguousarray(self.coeffs, dtype=np.float32)
        background = np.ascontiguousarray(self.background, dtype=np.float32)
        b, rows, cols = int(self.bins), int(self.rows), int(self.cols)
        if b < 2 or coeffs.shape != (b, b, 3, 6):
            raise TactbenchError(
                f"calibration coefficients have shape {coeffs.shape}, expected ({b}, {b}, 3, 6); "
                "regenerate the table with tactbench calibrate"
            )
        if background.shape != (rows, cols, 3):
            raise TactbenchError(
                f"calibration background has shape {background.shape}, expected "
                f"({rows}, {cols}, 3); regenerate the table with tactbench calibrate"
            )
        if not (np.isfinite(coeffs).all() and np.isfinite(background).all()):
            raise TactbenchError(
                "calibration table holds NaN or infinite values; regenerate it"
            )
        coeffs.setflags(write=False)
        background.setflags(write=False)
        for name, value in (("coeffs", coeffs), ("background", background), ("bins", b),
                            ("rows", rows), ("cols", cols), ("meta", dict(self.meta))):
            object.__setattr__(self, name, value)

    def __reduce__(self):  # pickle the fields: unpickling checks them and freezes the arrays
        return (CalibrationTable, (self.bins, self.coeffs, self.rows, self.cols,
                                   self.background, self.sensor, self.meta, self.shadows))


def poly_rescale_matrix(ax: float, bx: float, ay: float, by: float) -> np.ndarray:
    """6x6 matrix M with ``w_new = M @ w`` for the substitution x_t = ax*x + bx, y_t = ay*y + by.

    ``w`` are coefficients of [x_t^2, y_t^2, x_t y_t, x_t, y_t, 1] in the table's coordinates;
    ``w_new`` evaluate the same function in the new coordinates (x, y). Exact (degree <= 2).
    """
    m = np.zeros((6, 6))
    m[0, 0] = ax * ax
    m[1, 1] = ay * ay
    m[2, 2] = ax * ay
    m[3, [0, 2, 3]] = [2 * ax * bx, ax * by, ax]
    m[4, [1, 2, 4]] = [2 * ay * by, bx * ay, ay]
    m[5] = [bx * bx, by * by, bx * by, bx, by, 1.0]
    return m


def rescale_table(table: CalibrationTable, rows: int, cols: int) -> CalibrationTable:
    """The same calibration evaluated at another image size (same field of view).

    Pixel centres map as x_t = (x + 0.5) * cols_t / cols - 0.5 (likewise rows); slopes are
    dimensionless, so the (magnitude, direction) bins are unchanged. The background is resized
    with area / linear interpolation.
    """
    if (rows, cols) == (table.rows, table.cols):
        return table
    ax, ay = table.cols / cols, table.rows / rows
    m = poly_rescale_matrix(ax, 0.5 * ax - 0.5, ay, 0.5 * ay - 0.5)
    coeffs = (table.coeffs.astype(np.float64) @ m.T).astype(np.float32)
    shrink = rows * cols < table.rows * table.cols
    background = cv2.resize(np.asarray(table.background), (cols, rows),
                            interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)
    meta = {**table.meta, "rescaled_from": f"{table.rows}x{table.cols}"}
    # the shadow rays step in fractions of the image width: they need no rescaling
    return CalibrationTable(table.bins, coeffs, rows, cols, background, table.sensor, meta,
                            table.shadows)


def save_calibration(table: CalibrationTable, path: str | Path) -> Path:
    """Write ``table`` as a compressed npz (float32 coeffs, uint8 background, JSON meta)."""
    path = Path(path)
    if path.suffix != ".npz":
        raise TactbenchError(f"calibration output {path} must end in .npz; rename it")
    path.parent.mkdir(parents=True, exist_ok=True)
    background = np.clip(np.rint(table.background), 0, 255).astype(np.uint8)
    shadows = {} if table.shadows is None else {
        SHADOW_KEYS[0]: table.shadows.values, SHADOW_KEYS[1]: table.shadows.directions}
    np.savez_compressed(
        path, coeffs=table.coeffs.astype(np.float32), bins=np.int64(table.bins),
        rows=np.int64(table.rows), cols=np.int64(table.cols), background=background,
        sensor=np.str_(table.sensor), meta=np.str_(json.dumps(table.meta, sort_keys=True)),
        **shadows,
    )
    return path


def _read_npz(path: Path) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise TactbenchError(
            f"calibration file {path} does not exist; give an existing .npz or 'default'"
        )
    try:
        data = np.load(path, allow_pickle=False)
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as err:
        raise TactbenchError(
            f"calibration file {path} is not a readable npz ({type(err).__name__}); "
            "give a table written by tactbench calibrate or a Taxim polycalib.npz"
        ) from None
    if not isinstance(data, np.lib.npyio.NpzFile):  # a bare .npy array
        raise TactbenchError(
            f"calibration file {path} holds one bare array, not a table; give a .npz written "
            "by tactbench calibrate or a Taxim polycalib.npz"
        )
    try:
        with data:
            return {k: data[k] for k in data.files}
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as err:
        raise TactbenchError(
            f"calibration file {path} is damaged ({type(err).__name__}); regenerate it"
        ) from None


def _from_taxim(data: dict[str, np.ndarray], path: Path, shape: tuple[int, int],
                sensor: SensorSpec) -> CalibrationTable:
    try:
        bins = int(data["bins"])
    except (TypeError, ValueError):
        raise TactbenchError(f"Taxim table {path} has bins {str(data['bins'])!r}, not a whole "
                             "number; give an unmodified polycalib.npz") from None
    grads = []
    for key in ("grad_b", "grad_g", "grad_r"):  # Taxim's "r" is blue (OpenCV BGR): reverse
        g = np.asarray(data[key], dtype=np.float64)
        if g.shape != (bins, bins, 6):
            raise TactbenchError(
                f"Taxim table {path} has {key} of shape {g.shape}, expected ({bins}, {bins}, 6);"
                " give an unmodified polycalib.npz"
            )
        grads.append(g)
    coeffs = np.stack(grads, axis=2)
    if not np.isfinite(coeffs).all():
        raise TactbenchError(f"Taxim table {path} holds NaN or infinite values; re-export it")
    rows, cols = shape
    background = np.broadcast_to(np.float32(TAXIM_FLAT_BACKGROUND), (rows, cols, 3))
    meta = {"source": f"taxim:{path.name}", "format": "taxim",
            "background": "flat " + "/".join(f"{v:g}" for v in TAXIM_FLAT_BACKGROUND)}
    return CalibrationTable(bins, coeffs, rows, cols, background, sensor.name, meta)


def _from_own(data: dict[str, np.ndarray], path: Path) -> CalibrationTable:
    try:
        bins, rows, cols = int(data["bins"]), int(data["rows"]), int(data["cols"])
        meta = json.loads(str(data["meta"]))
    except (TypeError, ValueError) as err:
        raise TactbenchError(
            f"calibration file {path} has unreadable bins/rows/cols/meta ({err}); regenerate it"
        ) from None
    coeffs = np.asarray(data["coeffs"])
    background = np.asarray(data["background"])
    if coeffs.dtype.kind != "f" or background.dtype.kind not in "uif":
        raise TactbenchError(
            f"calibration file {path} has coeffs of dtype {coeffs.dtype} and background of "
            f"dtype {background.dtype}; expected float coeffs and a uint8 image, regenerate it"
        )
    if not isinstance(meta, dict):
        raise TactbenchError(f"calibration file {path} has non-dict meta; regenerate it")
    shadows = None
    if SHADOW_KEYS[0] in data:
        shadows = shadow_table_from_arrays(data[SHADOW_KEYS[0]], data[SHADOW_KEYS[1]], path)
    try:
        return CalibrationTable(bins, coeffs, rows, cols, background, str(data["sensor"]), meta,
                                shadows)
    except TactbenchError as err:
        raise TactbenchError(f"calibration file {path}: {err}") from None


def load_calibration(path_or_default: str | Path, sensor: SensorSpec, *,
                     taxim_shape: tuple[int, int] = TAXIM_SHAPE) -> CalibrationTable:
    """Load a calibration table and express it at ``sensor``'s image size.

    Args:
        path_or_default: ``"default"`` for the shipped ``assets/calibration/<sensor>.npz``, or a
            path to a table written by :func:`save_calibration`, or a Taxim ``polycalib.npz``
            (keys ``bins, grad_r, grad_g, grad_b``; converted from BGR to RGB order, given the
            flat background ``TAXIM_FLAT_BACKGROUND``; taken to be at ``taxim_shape``).
        sensor: the sensor the table will render for; the polynomial is rescaled to its size.

    Raises:
        TactbenchError: missing/unreadable file, wrong keys or shapes, NaN values.
    """
    if str(path_or_default) == "default":
        path = assets_dir() / "calibration" / f"{sensor.name}.npz"
        if not path.is_file():
            raise TactbenchError(
                f"no shipped calibration for sensor {sensor.name!r} ({path}); run "
                f"python -m tactbench.sensor.make_default_calibration --sensor {sensor.name}"
            )
    else:
        path = Path(path_or_default)
    data = _read_npz(path)
    keys = set(data)
    if _OWN_KEYS <= keys:
        table = _from_own(data, path)
    elif _TAXIM_KEYS <= keys:
        table = _from_taxim(data, path, taxim_shape, sensor)
    else:
        raise TactbenchError(
            f"calibration file {path} has keys {sorted(keys)}; expected "
            f"{sorted(_OWN_KEYS)} (tactbench) or {sorted(_TAXIM_KEYS)} (Taxim)"
        )
    if _OWN_KEYS <= keys and table.rows * sensor.cols != table.cols * sensor.rows:
        raise TactbenchError(
            f"calibration {path} is for {table.rows}x{table.cols} images (sensor "
            f"{table.sensor or 'unknown'}) but {sensor.name} has {sensor.rows}x{sensor.cols}: its "
            f"lookup would be stretched; pass the calibration of {sensor.name} or --sensor "
            f"{table.sensor or 'NAME'}"
        )
    return rescale_table(table, sensor.rows, sensor.cols)
