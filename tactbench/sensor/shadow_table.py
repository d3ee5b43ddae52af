"""Taxim's calibrated shadow table: measured shadows cast outward from the contact boundary.

Taxim's ``shadowTable.npz`` holds, per colour channel, per outward direction (63 bins of 0.1 rad
over [0, 2 pi)) and per gel indentation (9 bins of 0.1 mm, the seventh starting at 0.4 mm), the
intensity change measured along a ray away from the contact, one value per ``1/512`` of the
image width. For every pixel just outside the contact (the contact mask dilated by
``attachment`` of the width), a fan of 4 rays within +-0.1 rad of the direction away from the
contact is walked; where the gel ahead is less indented than at the start, the change there is
lowered to the table's value (the minimum over all rays). The change is then blurred (sigma
0.0017 x width) and, after the background is added, the image (sigma 0.0031 x width), as
Taxim does. Channel order: the table is BGR (OpenCV), flipped to RGB on reading.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from tactbench.errors import TactbenchError

DIRECTION_STEP = 0.1  # rad per direction bin
HEIGHT_STEP = 1e-4  # metres per height bin
HEIGHT_ZERO = 4e-4  # metres, the indentation of height bin 6
FAN = np.linspace(-0.1, 0.1, 4)  # rad around the outward direction
STEP_REL = 1.0 / 512  # ray step, fraction of the image width
ATTACH_REL = 0.0078125  # dilation of the contact mask (each side), fraction of the width
BLUR_REL = 0.00171875  # blur of the shadowed change, fraction of the width
FINAL_REL = 0.003125  # blur of the shadowed image, fraction of the width


@dataclass(frozen=True, eq=False)
class ShadowTable:
    """A Taxim shadow table: ``values`` (3, directions, heights, steps) float32 grey-level
    changes in RGB order, ``inf`` past each ray's end; ``directions`` (directions,) rad."""

    values: np.ndarray
    directions: np.ndarray


def shadow_table_from_arrays(values: np.ndarray, directions: np.ndarray,
                             where: str | Path) -> ShadowTable:
    """A ShadowTable from stored arrays, checked (one-line TactbenchError naming ``where``)."""
    values = np.asarray(values, dtype=np.float32)
    directions = np.asarray(directions, dtype=np.float64)
    if values.ndim != 4 or values.shape[0] != 3 or values.shape[1] != len(directions) \
            or np.isnan(values).any() or not np.isfinite(directions).all():
        raise TactbenchError(f"{where}: the shadow table has shape {values.shape} with "
                             f"{len(directions)} directions; regenerate the calibration")
    return ShadowTable(values, directions)


def load_shadow_table(path: str | Path) -> ShadowTable:
    """Read Taxim's ``shadowTable.npz`` (keys ``shadowTable`` (3, D, H) of lists, BGR order,
    and ``shadowDirections``). Its lists are pickled objects: read only files you trust,
    such as the taxim wheel's."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=True) as data:
            table, directions = data["shadowTable"], np.asarray(data["shadowDirections"], float)
    except (OSError, KeyError, ValueError, EOFError) as err:
        raise TactbenchError(f"{path} is not Taxim's shadowTable.npz ({type(err).__name__}); "
                             "give the file of the taxim wheel's calib folder") from None
    if table.ndim != 3 or table.shape[0] != 3 or table.shape[1] != len(directions):
        raise TactbenchError(f"{path}: shadowTable has shape {table.shape}, expected (3, "
                             f"{len(directions)}, heights)")
    steps = max(len(v) for v in table.ravel())
    values = np.full((*table.shape, steps), np.inf, np.float32)
    for idx in np.ndindex(table.shape):
        ray = np.asarray(table[idx], dtype=np.float32)
        values[idx][:len(ray)] = ray
    return shadow_table_from_arrays(np.ascontiguousarray(values[::-1]), directions, path)


def _odd(sigma: float) -> int:
    k = int(np.ceil(3 * sigma)) * 2 + 1
    return max(k, 3)


def shadowed_change(change: np.ndarray, gel_px: np.ndarray, contact: np.ndarray,
                    table: ShadowTable, pixel_size: float) -> np.ndarray:
    """``change`` (H, W, 3) float32 with the table's shadows cast from the boundary of
    ``contact`` (H, W) bool over the gel indentation ``gel_px`` (H, W, pixels), then blurred."""
    rows, cols = gel_px.shape
    k = int(round(2 * ATTACH_REL * cols))  # Taxim: two box passes of half this size
    dilated = contact.astype(np.uint8)
    for size in (k // 2 + k % 2, k // 2):
        if size > 0:
            dilated = cv2.dilate(dilated, np.ones((size, size), np.uint8))
    ys, xs = np.nonzero(dilated.astype(bool) & ~contact)
    out = change.copy()
    if len(ys):
        rr, cc = np.clip(np.arange(rows), 1, rows - 2), np.clip(np.arange(cols), 1, cols - 2)
        gy = 0.5 * (gel_px[rr + 1][:, cc] - gel_px[rr - 1][:, cc])
        gx = 0.5 * (gel_px[rr][:, cc + 1] - gel_px[rr][:, cc - 1])
        outward = np.arctan2(gy[ys, xs], gx[ys, xs]) + np.pi
        d_idx = np.minimum((outward / DIRECTION_STEP).astype(int), len(table.directions) - 1)
        h_idx = np.floor((gel_px[ys, xs] * pixel_size - HEIGHT_ZERO) / HEIGHT_STEP).astype(int)
        h_idx += 6
        keep = (h_idx >= 0) & (h_idx < table.values.shape[2])
        ys, xs, d_idx, h_idx = ys[keep], xs[keep], d_idx[keep], h_idx[keep]
        rays = table.values[:, d_idx, h_idx]  # (3, n, steps)
        step = STEP_REL * cols * (np.arange(rays.shape[-1]) + 1)
        theta = table.directions[d_idx][:, None] + FAN[None, :]  # (n, fan)
        tx = (xs[:, None, None] + step * np.cos(theta)[..., None]).astype(int)
        ty = (ys[:, None, None] + step * np.sin(theta)[..., None]).astype(int)
        inside = (tx >= 0) & (tx < cols) & (ty >= 0) & (ty < rows)
        txc, tyc = np.clip(tx, 0, cols - 1), np.clip(ty, 0, rows - 1)
        lower = gel_px[tyc, txc] < gel_px[ys, xs][:, None, None]
        valid = inside & lower & np.isfinite(rays[0])[:, None, :]
        n, fan, s = np.nonzero(valid)
        flat = ty[n, fan, s] * cols + tx[n, fan, s]
        for c in range(3):
            shadow = np.full(rows * cols, np.inf, np.float32)
            np.minimum.at(shadow, flat, rays[c, n, s])
            np.minimum(out[..., c], shadow.reshape(rows, cols), out=out[..., c])
    sigma = BLUR_REL * cols
    return cv2.GaussianBlur(out, (_odd(sigma),) * 2, sigma)


def shadowed_image(change: np.ndarray, background: np.ndarray, gel_px: np.ndarray,
                   contact: np.ndarray, table: ShadowTable, pixel_size: float) -> np.ndarray:
    """(H, W, 3) float32 image: background + the shadowed change, blurred as Taxim does."""
    image = np.asarray(background, np.float32) + shadowed_change(change, gel_px, contact, table,
                                                                 pixel_size)
    sigma = FINAL_REL * gel_px.shape[1]
    return cv2.GaussianBlur(image, (_odd(sigma),) * 2, sigma)
