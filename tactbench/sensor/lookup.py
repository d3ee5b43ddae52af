"""Taxim's per-pixel lookup, compiled, with bins found without transcendental functions.

Taxim bins a pixel by ``i = floor(arctan(|grad|) / d)`` and ``j = floor((atan2(gy, gx) + pi) /
D)`` (``d = 0.5 pi / (bins - 1)``, ``D = 2 pi / (bins - 1)``). numpy's ``arctan`` and
``arctan2`` take other code paths on other CPUs (AVX-512, AVX2), so a pixel near a bin edge
lands in another bin on another machine. Here each angle is replaced by a monotone function of
it that needs only ``+ - * /`` (exactly rounded everywhere):

- slope: ``u = t / (1 + t)`` of ``t = |grad| = tan(slope)``, in [0, 1];
- direction: the "diamond angle" ``p`` in [-2, 2] (``gy / (|gx| + |gy|)`` folded by quadrant),
  -2 at -pi, 0 at 0, 1 at pi / 2, 2 at pi;

and the bin is the number of bin edges, mapped the same way, at or below the value (floor
semantics; edges on the axes and at 45 degrees are exact). A table of ``CELLS`` uniform cells
over each coordinate gives the edges below a cell and the next edge, so the bin costs two
gathers and a comparison. The kernels then evaluate ``w[i, j] . [x^2, y^2, xy, x, y, 1]`` in
float32 with separate multiplies and adds (numba does not fuse them), a row at a time, in
three loops: the slopes of the row (without branches, so the compiler puts it on SIMD lanes),
the bins of its sloped pixels, and their polynomials. Separate loops keep each one's values in
registers; running them over views that start at the box's first column and reading the table
at unsigned offsets frees them of numba's negative-index tests. :func:`render_lookup` makes the
whole image (background, camera noise, change, rounding to uint8) in that one pass.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit

CELLS = 4096


@dataclass(frozen=True)
class BinTables:
    """Cell tables of one ``bins`` value (see the module docstring); read-only arrays."""

    mag_below: np.ndarray  # (CELLS,) int32 edges strictly below the cell (with margin)
    mag_edge: np.ndarray  # (CELLS,) float32 first edge at or above that, inf if none
    dir_below: np.ndarray
    dir_edge: np.ndarray


def _quarter(frac: float) -> float:
    """tan(a) / (1 + tan(a)) for a = frac x 90 degrees, exact at 0, 45 and 90 degrees."""
    if frac in (0.0, 0.5, 1.0):
        return frac
    s, c = math.sin(frac * math.pi / 2.0), math.cos(frac * math.pi / 2.0)
    return s / (s + c)


def _cells(edges: np.ndarray, lo: float, hi: float) -> tuple[np.ndarray, np.ndarray]:
    # The margin (a hundredth of a cell) covers the float32 rounding of a value's cell index.
    starts = lo + (hi - lo) * (np.arange(CELLS) - 0.01) / CELLS
    below = np.searchsorted(edges, starts, side="left").astype(np.int32)
    nxt = np.append(edges, np.inf).astype(np.float32)[below]
    return below, nxt


@lru_cache(maxsize=8)
def bin_tables(bins: int) -> BinTables:
    """The cell tables of a ``bins`` x ``bins`` lookup (pure function of ``bins``, cached)."""
    n = bins - 1
    mag = np.array([_quarter(k / n) for k in range(1, n + 1)])  # k / n of 90 degrees
    direction = np.array([-2.0 + (4 * k) // n + _quarter(((4 * k) % n) / n)
                          for k in range(1, n + 1)])  # -180 + k / n of 360 degrees
    if np.any(np.diff(mag) * CELLS <= 2) or np.any(np.diff(direction) * CELLS / 4 <= 2):
        raise ValueError(f"{bins} bins are too many for {CELLS} lookup cells")
    tables = BinTables(*_cells(mag, 0.0, 1.0), *_cells(direction, -2.0, 2.0))
    for array in vars(tables).values():
        array.setflags(write=False)
    return tables


@njit(cache=True, nogil=True, inline="always")
def _bin(value, lo, scale, below, edge):  # pragma: no cover - compiled
    cell = min(max(int((value - lo) * scale), 0), below.shape[0] - 1)
    return below[cell] + (1 if value >= edge[cell] else 0)


@njit(cache=True, nogil=True, error_model="numpy")
def _slopes(up, mid, dn, t, u, p):  # pragma: no cover - compiled
    """|grad| ``t``, ``u = t / (1 + t)`` and the diamond angle ``p`` of one row's pixels from
    rows ``up`` (r + 1), ``dn`` (r - 1) and ``mid`` (r, one more pixel on each side). A loop
    without branches, so it runs on SIMD lanes; flat pixels get p = NaN, never read."""
    half, one, two = np.float32(0.5), np.float32(1.0), np.float32(2.0)
    for c in range(t.shape[0]):
        gy = (up[c] - dn[c]) * half
        gx = (mid[c + 2] - mid[c]) * half
        tc = np.sqrt(gx * gx + gy * gy)
        t[c] = tc
        u[c] = tc / (one + tc)
        q = gy / (abs(gx) + abs(gy))
        p[c] = q if gx >= 0 else np.copysign(two, gy) - q  # -0.0: -pi, as atan2


@njit(cache=True, nogil=True, error_model="numpy")
def _row_bins(t, u, p, bins, tables, flat_slope, ramp_tan, ramp_scale, kk,
              ww):  # pragma: no cover - compiled
    """Per pixel of a row span: ``kk`` = 18 x the flat bin index (the offset of its
    coefficients), -1 where |grad| ``t`` <= flat_slope (no change), and ``ww`` the first-bin
    ramp weight. All arrays are views that start at the span's first column (indices never
    negative: no wrap-around tests)."""
    mag_below, mag_edge, dir_below, dir_edge = tables
    n_cells = np.float32(mag_below.shape[0])
    one, third = np.float32(1.0), np.float32(1 / 3)
    last = bins - 1
    for c in range(t.shape[0]):
        tc = t[c]
        if not tc > flat_slope:
            kk[c] = -1
            continue
        i = _bin(u[c], np.float32(0.0), n_cells, mag_below, mag_edge)
        j = _bin(p[c], np.float32(-2.0), n_cells / np.float32(4.0), dir_below, dir_edge)
        kk[c] = (min(i, last) * bins + min(j, last)) * 18
        w = one  # the ramp reaches 1 at half the first bin: only that bin needs it
        if i == 0 and ramp_scale > 0:
            tcl = min(tc, ramp_tan)
            w = min(one, (tcl - tcl * tcl * tcl * third) * ramp_scale)
        ww[c] = w


@njit(cache=True, nogil=True, error_model="numpy")
def _row_add(x0, y, coeffs, kk, ww, value):  # pragma: no cover - compiled
    """``value`` (3 x span,) += the colour change of the span's pixels from column x0 of row
    y, whose bins :func:`_row_bins` found; ``coeffs`` is the flat (bins * bins * 18,) table.
    Unsigned offsets: the polynomial's loads carry no wrap-around tests."""
    for c in range(kk.shape[0]):
        k = kk[c]
        if k < 0:
            continue
        w, x = ww[c], np.float32(x0 + c)
        for ch in range(3):
            q, e = np.uint64(k + 6 * ch), np.uint64(3 * c + ch)
            value[e] += ((coeffs[q] * x + coeffs[q + _U2] * y + coeffs[q + _U3]) * x
                         + (coeffs[q + _U1] * y + coeffs[q + _U4]) * y + coeffs[q + _U5]) * w


_U1, _U2, _U3, _U4, _U5 = (np.uint64(v) for v in range(1, 6))


@njit(cache=True, nogil=True, error_model="numpy")
def _add_row(h_px, r, c0, c1, coeffs, bins, tables, flat_slope, ramp_tan, ramp_scale, value,
             t, u, p, kk, ww):  # pragma: no cover - compiled
    """``value`` (cols * 3,) += the colour change of row ``r``, columns c0..c1. t, u, p, ww:
    (cols,) float32 and kk (cols,) int64 scratch."""
    rows, cols = h_px.shape
    rr = min(max(r, 1), rows - 2)  # border pixels copy their inner neighbour's gradient
    a0, a1 = max(c0, 1), min(c1, cols - 1)
    _slopes(h_px[rr + 1, a0:a1], h_px[rr, a0 - 1:a1 + 1], h_px[rr - 1, a0:a1],
            t[a0:a1], u[a0:a1], p[a0:a1])
    for c, inner in ((0, 1), (cols - 1, cols - 2)):
        if c0 <= c < c1:
            t[c], u[c], p[c] = t[inner], u[inner], p[inner]
    span = slice(c0, c1)
    _row_bins(t[span], u[span], p[span], bins, tables, flat_slope, ramp_tan, ramp_scale,
              kk[span], ww[span])
    _row_add(c0, np.float32(r), coeffs, kk[span], ww[span], value[3 * c0:3 * c1])


@njit(cache=True, nogil=True)
def _scratch(cols):  # pragma: no cover - compiled
    """The (cols,) rows t, u, p, kk, ww that :func:`_add_row` works in."""
    f = np.float32
    return (np.empty(cols, f), np.empty(cols, f), np.empty(cols, f), np.empty(cols, np.int64),
            np.empty(cols, f))


@njit(cache=True, nogil=True)
def add_lookup_change(h_px, box, coeffs, bins, tables, flat_slope, ramp_tan, ramp_scale,
                      image):  # pragma: no cover - compiled
    """Add the lookup colour change of ``h_px`` (H, W) float32 pixel units to ``image``.

    ``box`` = (r0, r1, c0, c1) bounds the pixels processed; gradients are central differences
    with the centre clamped to the interior (border pixels copy their inner neighbour, as
    Taxim pads). ``coeffs`` is the (bins * bins * 18,) float32 table, bin-major, then
    channel, then term. Pixels with |grad| <= flat_slope are left alone; with ``ramp_scale``
    > 0 the change is scaled by min(1, arctan(min(t, ramp_tan)) * ramp_scale) (arctan by its
    cubic Taylor term, exact to 1e-10 below ramp_tan), else by 1.
    """
    rows, cols = h_px.shape
    scratch = _scratch(cols)
    flat_image = image.reshape(rows, cols * 3)
    for r in range(box[0], box[1]):
        _add_row(h_px, r, box[2], box[3], coeffs, bins, tables, flat_slope, ramp_tan,
                 ramp_scale, flat_image[r], *scratch)


@njit(cache=True, nogil=True)
def render_lookup(h_px, box, coeffs, bins, tables, flat_slope, ramp_tan, ramp_scale,
                  background, noise_words, quantiles, noise_std, out):  # pragma: no cover
    """The whole image in one pass: ``out`` (H, W, 3) uint8 = round(clip(background + noise +
    change, 0, 255)), round half to even as ``cv2.convertScaleAbs``.

    The noise of element e (C order) is ``quantiles[noise_words[e]] * noise_std`` (no noise
    when ``noise_words`` is empty); the change is :func:`add_lookup_change`'s. The same
    floating-point operations in the same order as adding those arrays one after the other.
    """
    rows, cols = h_px.shape
    n = cols * 3
    scratch = _scratch(cols)
    value = np.empty(n, np.float32)
    zero, top = np.float32(0.0), np.float32(255.0)
    flat_background, flat_out = background.reshape(rows, n), out.reshape(rows, n)
    for r in range(rows):
        bg = flat_background[r]
        if noise_words.shape[0]:
            words = noise_words[r * n:(r + 1) * n]
            for e in range(n):
                value[e] = quantiles[words[e]] * noise_std + bg[e]
        else:
            value[:] = bg
        if box[0] <= r < box[1]:
            _add_row(h_px, r, box[2], box[3], coeffs, bins, tables, flat_slope, ramp_tan,
                     ramp_scale, value, *scratch)
        row = flat_out[r]
        for e in range(n):
            row[e] = np.uint8(np.rint(min(max(value[e], zero), top)))
