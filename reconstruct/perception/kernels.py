"""Compiled passes of the learned perceptions around their integer programs: the input integers
from the images, the changed-pixel test, the U-Net head's exact upsampling to the image, its
unit normals, and the camera view's fixed-point rays.

Integer sums, then one float64 multiply and one add per value (no fused multiply-add, no
reassociation): the same bits as the numpy expressions they replace, on every CPU.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def block_inputs(rgb, no_contact, pool):  # pragma: no cover - compiled
    """(K, 8, H / pool, W / pool) float32: pool x pool block sums of 2 x image - 255 (3),
    image - frame (3), 2 x column - (W - 1), 2 x row - (H - 1); from (K, H, W, 3) uint8."""
    k, h, w, _ = rgb.shape
    hp, wp = h // pool, w // pool
    out = np.zeros((k, 8, hp, wp), np.float32)
    for r in range(hp):
        row_sum = 0
        for dr in range(pool):
            row_sum += 2 * (r * pool + dr) - (h - 1)
        for c in range(wp):
            col_sum = 0
            for dc in range(pool):
                col_sum += 2 * (c * pool + dc) - (w - 1)
            for i in range(k):
                out[i, 6, r, c] = col_sum * pool
                out[i, 7, r, c] = row_sum * pool
                for ch in range(3):
                    image, change = 0, 0
                    for dr in range(pool):
                        for dc in range(pool):
                            v = np.int32(rgb[i, r * pool + dr, c * pool + dc, ch])
                            image += 2 * v - 255
                            change += v - np.int32(no_contact[r * pool + dr, c * pool + dc, ch])
                    out[i, ch, r, c] = image
                    out[i, 3 + ch, r, c] = change
    return out


@njit(cache=True, nogil=True)
def head_outputs(acc, f, scale, offset):  # pragma: no cover - compiled
    """(K, C, h f, w f) float64 ``bilinear_up(acc) * scale + offset`` per channel, from the
    (K, C, h, w) integer head sums (float32 holding integers): the upsampling by ``f``
    (align_corners=False, edges clamped) in exact int64 units of 1/(2f)^2, ``scale`` already
    divided by (2f)^2."""
    k, nc, h, w = acc.shape
    two = 2 * f
    x0, x1, wx1 = bilinear_taps(w, f)
    y0, y1, wy1 = bilinear_taps(h, f)
    out = np.empty((k, nc, h * f, w * f))
    for i in range(k):
        for c in range(nc):
            for y in range(h * f):
                a, b, wb = y0[y], y1[y], wy1[y]
                for x in range(w * f):
                    p, q, wq = x0[x], x1[x], wx1[x]
                    top = np.int64(acc[i, c, a, p]) * (two - wq) + np.int64(acc[i, c, a, q]) * wq
                    low = np.int64(acc[i, c, b, p]) * (two - wq) + np.int64(acc[i, c, b, q]) * wq
                    v = top * (two - wb) + low * wb
                    out[i, c, y, x] = np.float64(v) * scale[c] + offset[c]
    return out


@njit(cache=True, nogil=True)
def bilinear_taps(n, f):  # pragma: no cover - compiled
    """Lower and upper source index and the upper weight (units of 1/(2f)) of each of the
    n f outputs of a bilinear upsampling by f (align_corners=False)."""
    lo = np.empty(n * f, np.int64)
    hi = np.empty(n * f, np.int64)
    w1 = np.empty(n * f, np.int64)
    for j in range(n * f):
        t = max(2 * j + 1 - f, 0)
        lo[j] = t // (2 * f)
        w1[j] = t - lo[j] * 2 * f
        hi[j] = min(lo[j] + 1, n - 1)
    return lo, hi, w1


@njit(cache=True, nogil=True)
def box_change(rgb, no_contact):  # pragma: no cover - compiled
    """(H, W) int32 sum over a 5x5 box (edges mirrored, as numpy's "reflect") of each pixel's
    channel-summed absolute difference from the no-contact frame."""
    h, w, _ = rgb.shape
    diff = np.empty((h, w), np.int32)
    for y in range(h):
        for x in range(w):
            d = 0
            for c in range(3):
                d += abs(np.int32(rgb[y, x, c]) - np.int32(no_contact[y, x, c]))
            diff[y, x] = d
    rows = np.zeros((h, w), np.int32)
    for y in range(h):
        for dy in range(-2, 3):
            yy = _mirror(y + dy, h)
            for x in range(w):
                rows[y, x] += diff[yy, x]
    out = np.zeros((h, w), np.int32)
    for y in range(h):
        for x in range(w):
            acc = 0
            for dx in range(-2, 3):
                acc += rows[y, _mirror(x + dx, w)]
            out[y, x] = acc
    return out


@njit(cache=True, nogil=True, inline="always")
def _mirror(i, n):  # pragma: no cover - compiled
    """Index i reflected into 0..n-1 without repeating the edge (numpy's "reflect")."""
    if i < 0:
        return -i
    if i >= n:
        return 2 * (n - 1) - i
    return i


@njit(cache=True, nogil=True)
def camera_rays(height, mask, normal, offset, iterations):  # pragma: no cover - compiled
    """The virtual camera's (depth, normal, hit) of one touch perceived on the gel grid: per
    camera pixel, ``iterations`` fixed-point steps of z = offset - height(bilinear at the
    ray's gel point), then mask and normal sampled nearest there (zero outside the image).

    float32 throughout, each multiply and add rounded on its own, in the order of the numpy
    expressions this replaces (``camera.py``). Heights are read from a copy with a border of
    zeros, so that rays inside the image need no bounds test."""
    h, w = height.shape
    padded = np.zeros((h + 2, w + 2), np.float32)
    padded[1:-1, 1:-1] = height
    one = np.float32(1.0)
    half = np.float32(0.5)
    off = np.float32(offset)
    cu, cv = np.float32(w / 2 - 0.5), np.float32(h / 2 - 0.5)
    depth = np.zeros((h, w), np.float32)
    out = np.zeros((h, w, 3), np.float32)
    hit = np.zeros((h, w), np.bool_)
    for r in range(h):
        y = np.float32(r) + half - np.float32(h / 2)
        for c in range(w):
            x = np.float32(c) + half - np.float32(w / 2)
            z = off
            for _ in range(iterations):
                factor = z / off
                z = off - _bilinear(padded, x * factor + cu, y * factor + cv, one)
            factor = z / off
            u = x * factor + cu
            v = y * factor + cv
            rr, cc = np.int64(np.floor(v + half)), np.int64(np.floor(u + half))
            if 0 <= rr < h and 0 <= cc < w and mask[rr, cc]:
                hit[r, c] = True
                depth[r, c] = z
                for k in range(3):
                    out[r, c, k] = normal[rr, cc, k]
    return depth, out, hit


@njit(cache=True, nogil=True, inline="always")
def _bilinear(padded, u, v, one):  # pragma: no cover - compiled
    """The image inside ``padded`` (a border of zeros) at float32 (u = column, v = row),
    bilinear, zero outside."""
    c0, r0 = np.floor(u), np.floor(v)
    fu, fv = u - c0, v - r0
    c, r = np.int64(c0) + 1, np.int64(r0) + 1  # into the padded copy
    ph, pw = padded.shape
    if 0 <= r and r + 1 < ph and 0 <= c and c + 1 < pw:
        a, b = padded[r, c], padded[r, c + 1]
        d, e = padded[r + 1, c], padded[r + 1, c + 1]
    else:  # a ray outside the border (a negative height): read zero where out of range
        a, b = _pixel(padded, r, c), _pixel(padded, r, c + 1)
        d, e = _pixel(padded, r + 1, c), _pixel(padded, r + 1, c + 1)
    top = a * (one - fu) + b * fu
    bottom = d * (one - fu) + e * fu
    return top * (one - fv) + bottom * fv


@njit(cache=True, nogil=True, inline="always")
def _pixel(image, r, c):  # pragma: no cover - compiled
    h, w = image.shape
    if 0 <= r < h and 0 <= c < w:
        return image[r, c]
    return np.float32(0.0)


@njit(cache=True, nogil=True)
def unit_normals(raw, bits):  # pragma: no cover - compiled
    """(K, H, W, 3) float32 unit normals from (K, 3, H, W) float64 raw head output: each
    vector over sqrt((x^2 + y^2) + z^2) (at least 1e-12), rounded to multiples of 2^-bits
    (``base.rounded``'s bits)."""
    k, _, h, w = raw.shape
    scale = 2.0 ** bits
    out = np.empty((k, h, w, 3), np.float32)
    for i in range(k):
        for y in range(h):
            for x in range(w):
                a, b, c = raw[i, 0, y, x], raw[i, 1, y, x], raw[i, 2, y, x]
                norm = max(np.sqrt(a * a + b * b + c * c), 1e-12)
                out[i, y, x, 0] = np.rint(a / norm * scale) / scale
                out[i, y, x, 1] = np.rint(b / norm * scale) / scale
                out[i, y, x, 2] = np.rint(c / norm * scale) / scale
    return out
