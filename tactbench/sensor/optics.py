"""Example-based GelSight optics (Taxim's polynomial lookup) from a gel height map.

For every pixel the gel height (in pixel units) gives central-difference gradients
``gy = dz/drow`` and ``gx = dz/dcol`` (interior pixels; border pixels copy their inner
neighbour, as Taxim pads), then ``mag = arctan(|grad|)`` and ``dir = atan2(gy, gx)``. This is
Taxim's convention: its code names the row difference ``dzdx`` and the column difference
``dzdy`` and computes ``atan2(dzdx, dzdy)``; its calibration uses ``atan2(-dy, -dx)`` for a pixel
at (row, column) offset (dy, dx) from a ball centre, i.e. the direction in which the height rises.
Bins: ``i = floor(mag / (0.5 pi / (bins - 1)))``, ``j = floor((dir + pi) / (2 pi / (bins - 1)))``,
clipped to ``[0, bins - 1]``. The image is ``background + w[i, j] . [x^2, y^2, xy, x, y, 1]``
plus Gaussian noise. Departures from Taxim (both switchable in :class:`OpticsConfig`): pixels
with |grad| <= ``flat_slope`` keep the background (Taxim evaluates bin (0, (bins - 1) // 2)
on flat gel), and first-bin changes fade linearly to 0 at zero slope (``ramp_first_bin``).
Only the bounding box of the non-zero heights is processed, by compiled passes
(``tactbench.sensor.lookup``) that find the bins without ``arctan`` so that every CPU gives the
same image; without shadows one pass makes the whole uint8 image, noise included.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.special import ndtri

from tactbench.errors import TactbenchError
from tactbench.sensor.calibration import CalibrationTable
from tactbench.sensor.deformation import nonzero_box
from tactbench.sensor.lookup import add_lookup_change, bin_tables, render_lookup
from tactbench.sensor.pcg64 import random_raw
from tactbench.sensor.presets import SensorSpec
from tactbench.sensor.shadow_table import shadowed_image

# Mid-point quantiles of the standard normal for 16-bit uniform integers (read-only constant).
_NORMAL_QUANTILES = ndtri((np.arange(65536) + 0.5) / 65536).astype(np.float32)
_NORMAL_QUANTILES.setflags(write=False)
# Without a contact mask, measured shadows start where the gel is this fraction of its deepest
# (the deformation's firm-contact threshold, ``DeformationConfig.contact_scale``).
CONTACT_FRACTION = 0.4

@dataclass(frozen=True)
class OpticsConfig:
    """Settings of :func:`render_tactile`.

    Attributes:
        noise_std: std of the additive Gaussian camera noise, grey levels (0 = none).
        flat_slope: pixels with |grad z| <= this (tan of the slope) keep the background. The
            blur tails of the deformation carry slopes of 1e-6..1e-4 over half the image; a
            table's first magnitude bin spans 0..0.75 deg and would paint them with its mean
            change (the physical change of a 1e-4 slope is ~0.01 grey level). 0 = only exactly
            flat pixels keep the background.
        ramp_first_bin: scale the change of first-magnitude-bin pixels by
            min(1, mag / half the bin width), so the image fades continuously into the
            background as the slope goes to 0 instead of jumping to the bin's mean change
            (a visible halo edge around blurred contacts). False = Taxim's plain lookup.
        shadows: cast approximate LED shadows next to steep contact walls (see ``_shadow_gain``).
        shadow_azimuths_deg: image-plane direction towards the red, green and blue light
            (0 = +columns, 90 = +rows); a shadow falls on the side away from each light.
        shadow_elevation_deg: elevation of the lights above the gel plane; a pixel is shadowed
            when the gel between it and the light rises above the line of sight.
        shadow_strength: fraction of that channel's intensity a full shadow removes.
        shadow_softness_px: sigma of the Gaussian that softens the shadow edge, pixels.
        shadow_max_px: longest shadow searched for, pixels.
    """

    noise_std: float = 2.0
    flat_slope: float = 1e-4
    ramp_first_bin: bool = True
    shadows: bool = False
    shadow_azimuths_deg: tuple[float, float, float] = (90.0, 210.0, 330.0)
    shadow_elevation_deg: float = 35.0
    shadow_strength: float = 0.35
    shadow_softness_px: float = 1.5
    shadow_max_px: int = 40


def angle_bins(mag: np.ndarray, direction: np.ndarray,
               bins: int) -> tuple[np.ndarray, np.ndarray]:
    """Taxim bin indices (i, j) of slope angles mag in [0, pi/2] and direction in [-pi, pi]."""
    i = np.floor(mag / (0.5 * np.pi / (bins - 1))).astype(np.intp)
    j = np.floor((direction + np.pi) / (2.0 * np.pi / (bins - 1))).astype(np.intp)
    return np.clip(i, 0, bins - 1), np.clip(j, 0, bins - 1)


def _lookup_args(h_px: np.ndarray, calib: CalibrationTable, flat_slope: float,
                 ramp_first_bin: bool) -> tuple:
    """The leading arguments of the compiled lookup kernels for height map ``h_px``."""
    # 3 px margin: everything outside has zero gradient even after the border copy.
    box = nonzero_box(h_px, 3) or (0, 0, 0, 0)
    r0, r1, c0, c1 = box
    if r1 > r0 and (r1 - r0 < 3 or c1 - c0 < 3):
        raise TactbenchError("height map is smaller than 3x3 pixels; give a full sensor image")
    bins = calib.bins
    step = 0.5 * np.pi / (bins - 1)  # width of a slope bin, radians
    t = bin_tables(bins)
    return (np.ascontiguousarray(h_px, dtype=np.float32), np.array(box, dtype=np.int64),
            calib.coeffs.reshape(-1), bins,
            (t.mag_below, t.mag_edge, t.dir_below, t.dir_edge), np.float32(flat_slope),
            np.float32(math.tan(step)), np.float32(2.0 / step if ramp_first_bin else 0.0))


def _add_change(image: np.ndarray, h_px: np.ndarray, calib: CalibrationTable,
                flat_slope: float, ramp_first_bin: bool) -> None:
    """Add the lookup colour change of height map ``h_px`` (pixel units) to ``image`` in place."""
    add_lookup_change(*_lookup_args(h_px, calib, flat_slope, ramp_first_bin), image)


def intensity_change(gel_height: np.ndarray, calib: CalibrationTable, sensor: SensorSpec,
                     flat_slope: float = 0.0, ramp_first_bin: bool = False) -> np.ndarray:
    """Lookup colour change (H, W, 3) float32 grey levels (no background, no noise).

    With the defaults this is Taxim's lookup, except that exactly flat pixels get no change.
    """
    h_px = np.asarray(gel_height, dtype=np.float32) / np.float32(sensor.pixel_size)
    out = np.zeros(h_px.shape + (3,), dtype=np.float32)
    _add_change(out, h_px, calib, flat_slope, ramp_first_bin)
    return out


def _noise_words(rng: np.random.Generator, n: int) -> np.ndarray:
    """n uint16 words of ``rng``'s raw bits, the draws of :func:`gaussian_noise`."""
    return random_raw(rng, (n + 3) // 4).view(np.uint16)[:n]


def gaussian_noise(rng: np.random.Generator, shape: tuple[int, ...], std: float) -> np.ndarray:
    """float32 N(0, std^2) samples by inverse-CDF lookup of 16-bit uniform integers.

    Each sample is one of 65536 equiprobable normal quantiles (|z| <= 4.33; std and kurtosis
    match a Gaussian to 1e-4), drawn from ``rng``'s raw bits: 4-5x faster than numpy's float32
    normals, and the same generator state gives the same array.
    """
    out = _NORMAL_QUANTILES.take(_noise_words(rng, int(np.prod(shape))))
    out *= np.float32(std)
    return out.reshape(shape)


def _shadow_gain(h_px: np.ndarray, config: OpticsConfig) -> np.ndarray:
    """Per-channel multiplicative shadow (H, W, 3) in [1 - strength, 1] (height field horizon).

    A simple stand-in for Taxim's calibrated shadow table: for the light of channel c at image
    azimuth a_c and elevation e, pixel p is shadowed when some gel point p + s u_c (s = 1 ..
    shadow_max_px pixels towards the light) is higher than h(p) + s tan(e) + 0.5 px. The binary
    mask is Gaussian-softened. Pixels inside the contact are shadowed too (by the far wall).
    """
    H, W = h_px.shape
    gain = np.ones((H, W, 3), dtype=np.float32)
    tan_e = np.tan(np.radians(config.shadow_elevation_deg))
    steps = int(min(config.shadow_max_px, np.ceil(h_px.max() / max(tan_e, 1e-6))))
    soft = int(np.ceil(3 * config.shadow_softness_px))
    box = nonzero_box(h_px > 0.5, steps + soft + 1)
    if box is None or steps < 1:
        return gain
    r0, r1, c0, c1 = box
    crop = h_px[r0:r1, c0:c1]
    h, w = crop.shape
    padded = np.pad(crop, steps, mode="constant")
    for c, az in enumerate(config.shadow_azimuths_deg):
        ux, uy = np.cos(np.radians(az)), np.sin(np.radians(az))
        horizon = np.full((h, w), -np.inf, dtype=np.float32)
        for s in range(1, steps + 1):
            dy, dx = int(round(s * uy)), int(round(s * ux))
            ahead = padded[steps + dy: steps + dy + h, steps + dx: steps + dx + w]
            np.maximum(horizon, ahead - np.float32(s * tan_e), out=horizon)
        mask = (horizon > crop + 0.5).astype(np.float32)
        if config.shadow_softness_px > 0:
            mask = cv2.GaussianBlur(mask, (0, 0), config.shadow_softness_px)
        gain[r0:r1, c0:c1, c] -= np.float32(config.shadow_strength) * mask
    return gain


def render_tactile(gel_height: np.ndarray, calib: CalibrationTable, sensor: SensorSpec,
                   config: OpticsConfig, rng: np.random.Generator | None,
                   contact: np.ndarray | None = None) -> np.ndarray:
    """Tactile image of a deformed gel.

    Args:
        gel_height: (H, W) float32 gel indentation in metres (>= 0), H, W = sensor rows, cols.
        calib: table at the sensor's size (``load_calibration(..., sensor)``); a table with
            measured shadows (``calib.shadows``) casts them from the contact's boundary.
        sensor: the sensor (for the pixel size that turns metres into pixel units).
        config: noise and shadow settings.
        rng: source of the camera noise; ``None`` adds no noise (deterministic image).
        contact: (H, W) bool firm-contact pixels for measured shadows (the deformation's
            contact region); None: the gel deeper than ``CONTACT_FRACTION`` of its maximum.

    Returns:
        (H, W, 3) uint8 RGB image.
    """
    gel_height = np.asarray(gel_height)
    if gel_height.shape != (calib.rows, calib.cols):
        raise TactbenchError(
            f"height map is {gel_height.shape} but the calibration is {calib.rows}x{calib.cols};"
            f" load the calibration with load_calibration(path, sensor) for this sensor"
        )
    if (sensor.rows, sensor.cols) != (calib.rows, calib.cols):
        raise TactbenchError(
            f"sensor {sensor.name} is {sensor.rows}x{sensor.cols} but the calibration is "
            f"{calib.rows}x{calib.cols}; load the calibration for this sensor"
        )
    h_px = np.multiply(gel_height, np.float32(1.0 / sensor.pixel_size), dtype=np.float32)
    noisy = rng is not None and config.noise_std > 0
    if calib.shadows is not None:
        image = _measured_shadows(h_px, calib, sensor, config, contact)
        if noisy:
            image += gaussian_noise(rng, image.shape, config.noise_std)
    elif not config.shadows:  # the usual case: one compiled pass makes the whole image
        words = _noise_words(rng, calib.background.size) if noisy else np.zeros(0, np.uint16)
        out = np.empty(calib.background.shape, np.uint8)
        render_lookup(*_lookup_args(h_px, calib, config.flat_slope, config.ramp_first_bin),
                      calib.background, words, _NORMAL_QUANTILES, np.float32(config.noise_std),
                      out)
        return out
    else:
        image = calib.background.copy()
        _add_change(image, h_px, calib, config.flat_slope, config.ramp_first_bin)
        image *= _shadow_gain(h_px, config)
        if noisy:
            image += gaussian_noise(rng, image.shape, config.noise_std)
    np.maximum(image, 0.0, out=image)
    return cv2.convertScaleAbs(image)  # rounds and saturates at 255


def _measured_shadows(h_px: np.ndarray, calib: CalibrationTable, sensor: SensorSpec,
                      config: OpticsConfig, contact: np.ndarray | None) -> np.ndarray:
    """(H, W, 3) float32 noise-free image with the table's measured shadows."""
    change = np.zeros(calib.background.shape, np.float32)
    _add_change(change, h_px, calib, config.flat_slope, config.ramp_first_bin)
    if contact is None:
        contact = h_px > CONTACT_FRACTION * float(h_px.max()) if h_px.max() > 0 else h_px > 0
    return shadowed_image(change, calib.background, h_px, contact, calib.shadows,
                          sensor.pixel_size)


def no_contact_frame(calib: CalibrationTable, sensor: SensorSpec, config: OpticsConfig,
                     rng: np.random.Generator | None) -> np.ndarray:
    """(H, W, 3) uint8 image of the undeformed gel (background and camera noise), the frame a
    real sensor records before a touch and learned perception compares each touch with."""
    flat = np.zeros((sensor.rows, sensor.cols), dtype=np.float32)
    return render_tactile(flat, calib, sensor, config, rng)
