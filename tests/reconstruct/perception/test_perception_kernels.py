"""The compiled perception passes and the mask's hole filling give the values of the numpy and
scipy expressions they replace, exactly."""

import numpy as np
import pytest
from scipy import ndimage

from reconstruct.perception.base import OUTPUT_BITS, changed_pixels, rounded
from reconstruct.perception.kernels import block_inputs, camera_rays, unit_normals
from reconstruct.perception.unet_perception import filled


def test_changed_pixels_is_the_mirrored_5x5_box_of_the_colour_change():
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (13, 17, 3), dtype=np.uint8)
    frame = rng.integers(0, 256, (13, 17, 3), dtype=np.uint8)
    diff = np.abs(rgb.astype(np.int32) - frame.astype(np.int32)).sum(-1)
    padded = np.pad(diff, 2, mode="reflect")
    box = sum(padded[dy:dy + 13, dx:dx + 17] for dy in range(5) for dx in range(5))
    for change in (0.0, 100.0, 300.0):
        assert np.array_equal(changed_pixels(rgb, frame, change), box > change * 25)


def test_block_inputs_are_block_sums_of_the_integer_channels():
    rng = np.random.default_rng(1)
    rgb = rng.integers(0, 256, (2, 8, 12, 3), dtype=np.uint8)
    frame = rng.integers(0, 256, (8, 12, 3), dtype=np.uint8)
    img = rgb.astype(np.int64)
    cols = np.broadcast_to(2 * np.arange(12) - 11, (2, 8, 12))
    rows = np.broadcast_to((2 * np.arange(8) - 7)[:, None], (2, 8, 12))
    chans = np.concatenate([2 * img - 255, img - frame, cols[..., None], rows[..., None]], -1)
    for pool in (1, 2, 4):
        sums = chans.reshape(2, 8 // pool, pool, 12 // pool, pool, 8).sum((2, 4))
        assert np.array_equal(block_inputs(rgb, frame, pool), sums.transpose(0, 3, 1, 2))


def _bilinear_numpy(image, u, v):
    """The numpy expressions camera_rays replaces: float32 bilinear sample, zero outside."""
    h, w = image.shape
    c0, r0 = np.floor(u), np.floor(v)
    fu, fv = u - c0, v - r0
    c, r = c0.astype(np.int64), r0.astype(np.int64)

    def at(rr, cc):
        inside = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
        return np.where(inside, image[np.clip(rr, 0, h - 1), np.clip(cc, 0, w - 1)], 0)

    top = at(r, c) * (1 - fu) + at(r, c + 1) * fu
    bottom = at(r + 1, c) * (1 - fu) + at(r + 1, c + 1) * fu
    return (top * (1 - fv) + bottom * fv).astype(np.float32)


@pytest.mark.parametrize("lift", [0.0, -4e-3])  # a negative height sends rays off the image
def test_camera_rays_give_the_numpy_fixed_point_bits(lift):
    rng = np.random.default_rng(2)
    rows, cols, offset = 24, 32, 0.02
    yy, xx = np.mgrid[0:rows, 0:cols]
    cap = np.maximum(0, 1.5e-3 - ((xx - 14) ** 2 + (yy - 11) ** 2) * 2e-5)
    height = (cap + lift * (xx < 3)).astype(np.float32)
    mask = height > 2e-4
    normal = rng.normal(size=(rows, cols, 3)).astype(np.float32)
    x = (np.arange(cols, dtype=np.float32) + 0.5 - cols / 2)[None, :]
    y = (np.arange(rows, dtype=np.float32) + 0.5 - rows / 2)[:, None]
    z = np.full((rows, cols), offset, np.float32)

    def ray_point(z):
        factor = z / np.float32(offset)
        return x * factor + (cols / 2 - 0.5), y * factor + (rows / 2 - 0.5)

    for _ in range(4):
        z = np.float32(offset) - _bilinear_numpy(height, *ray_point(z))
    u, v = ray_point(z)
    r, c = np.floor(v + 0.5).astype(np.int64), np.floor(u + 0.5).astype(np.int64)
    inside = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
    hit = inside & mask[np.clip(r, 0, rows - 1), np.clip(c, 0, cols - 1)]
    depth, out, got = camera_rays(height, mask, normal, offset, 4)
    assert np.array_equal(got, hit) and np.array_equal(depth, np.where(hit, z, 0))
    assert np.array_equal(out[hit], normal[r[hit], c[hit]]) and not out[~hit].any()


def test_unit_normals_are_the_rounded_numpy_normalisation():
    raw = np.random.default_rng(3).normal(size=(2, 3, 5, 7))
    norm = np.sqrt(raw[:, 0] * raw[:, 0] + raw[:, 1] * raw[:, 1] + raw[:, 2] * raw[:, 2])
    ref = rounded((raw / np.maximum(norm, 1e-12)[:, None]).transpose(0, 2, 3, 1))
    assert np.array_equal(unit_normals(raw, OUTPUT_BITS), ref)


def test_hole_filling_is_scipys():
    rng = np.random.default_rng(4)
    for density in (0.3, 0.5, 0.7, 0.9):
        mask = rng.random((40, 50)) < density
        assert np.array_equal(filled(mask), ndimage.binary_fill_holes(mask))
    assert not filled(np.zeros((4, 4), bool)).any() and filled(np.ones((4, 4), bool)).all()
