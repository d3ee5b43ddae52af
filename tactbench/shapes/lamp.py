"""Lamps standing along +y: table lamps (base, stem, shade) and jointed desk lamps (cm).

A table lamp is a revolved base-and-stem profile and a revolved shade: a thin shell open
at the bottom and closed at the top, which the stem reaches from inside. A desk lamp has
a round or square base, two straight arm rods joined by ball joints in the x-y plane and a
cone or dome shade at the end of the upper arm, its mouth tilted down towards +x.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from trimesh import creation
from trimesh import transformations as tf

from tactbench.shapes.mesh_ops import (
    Z_TO_Y,
    arc,
    cylinder,
    extrude_z,
    revolve_y,
    rounded_rect,
    union,
)

SECTIONS = 80
STYLES = ("drum", "empire", "dome", "desk")
_SHADE_TOP = {
    "drum": (0.85, 1.0),
    "empire": (0.45, 0.65),
    "dome": (0.12, 0.25),
    "cone": (0.2, 0.35),
}


def _f(x: float) -> float:
    return round(float(x), 4)


@dataclass(frozen=True)
class LampParams:
    """Lamp proportions (cm, relative to ``height``) and features."""

    style: str  # one of STYLES
    height: float
    base: str  # "round" | "square"
    base_radius: float  # / height
    base_height: float  # / height
    stem: str  # "straight" | "turned" | "bulbous" | "arm" (desk lamps)
    stem_radius: float  # / height
    shade: str  # "drum" | "empire" | "dome" | "cone"
    shade_radius: float  # mouth radius / height
    shade_top: float  # top radius / mouth radius
    shade_height: float  # / height
    finial: bool  # a knob on top of a table lamp's shade
    bulb: bool  # a bulb visible under the shade
    arm_lean: float  # desk: lower arm angle from vertical towards -x (degrees)
    arm_angle: float  # desk: upper arm angle above horizontal (degrees)
    head_tilt: float  # desk: shade axis angle from straight down towards +x (degrees)


def sample_lamp(rng: np.random.Generator, variant: int) -> LampParams:
    """Draw lamp parameters; the style (drum, empire, dome shade or desk lamp) cycles."""
    style = STYLES[variant % len(STYLES)]
    desk = style == "desk"
    shade = str(rng.choice(["cone", "dome"])) if desk else style
    return LampParams(
        style=style,
        height=_f(rng.uniform(35.0, 55.0) if desk else rng.uniform(30.0, 60.0)),
        base=str(rng.choice(["round", "square"], p=[0.65, 0.35])),
        base_radius=_f(rng.uniform(0.12, 0.2)),
        base_height=_f(rng.uniform(0.02, 0.05)),
        stem="arm" if desk else str(rng.choice(["straight", "turned", "bulbous"])),
        stem_radius=_f(rng.uniform(0.01, 0.02) if desk else rng.uniform(0.012, 0.025)),
        shade=shade,
        shade_radius=_f(rng.uniform(0.1, 0.16) if desk else rng.uniform(0.2, 0.32)),
        shade_top=_f(rng.uniform(*_SHADE_TOP[shade])),
        shade_height=_f(rng.uniform(0.18, 0.28) if desk else rng.uniform(0.28, 0.42)),
        finial=bool(not desk and rng.random() < 0.5),
        bulb=bool(rng.random() < 0.6),
        arm_lean=_f(rng.uniform(10.0, 35.0)),
        arm_angle=_f(rng.uniform(-15.0, 20.0)),
        head_tilt=_f(rng.uniform(15.0, 50.0)),
    )


def shade_profile(p: LampParams, y0: float, y1: float) -> np.ndarray:
    """(N, 2) profile of the shade shell between ``y0`` (mouth) and ``y1`` (closed top)."""
    rm = p.shade_radius * p.height
    rt = p.shade_top * rm
    hs = y1 - y0
    t = 0.025 * rm
    if p.shade == "dome":  # quarter ellipse, vertical at the mouth, flat at the top
        phi = np.linspace(0.0, np.pi / 2, 24)
        outer = np.column_stack([rt + (rm - rt) * np.cos(phi), y0 + hs * np.sin(phi)])
        inner = np.column_stack([rt + (rm - rt - t) * np.cos(phi), y0 + (hs - t) * np.sin(phi)])
    else:  # straight slanted wall, offset horizontally for a normal thickness t
        u = np.linspace(0.0, 1.0, 6)
        slant = np.hypot(rt - rm, hs) / hs
        outer = np.column_stack([rm + (rt - rm) * u, y0 + hs * u])
        yi = y0 + (hs - t) * u
        inner = np.column_stack([rm + (rt - rm) * (yi - y0) / hs - t * slant, yi])
    mid, half = 0.5 * (outer[0, 0] + inner[0, 0]), 0.5 * (outer[0, 0] - inner[0, 0])
    rim = arc(mid, y0, half, np.pi, 2 * np.pi, 8)[1:-1]
    return np.vstack([[[0.0, y1 - t]], inner[::-1], rim, outer, [[0.0, y1]]])


def _stem_radius(p: LampParams, y: np.ndarray, y_lo: float, y_hi: float) -> np.ndarray:
    rs = p.stem_radius * p.height
    u = np.clip((y - y_lo) / (y_hi - y_lo), 0.0, 1.0)
    if p.stem == "turned":  # beads along the stem
        bumps = sum(np.exp(-(((u - c) / 0.035) ** 2)) for c in (0.1, 0.45, 0.8))
        return rs * (1.0 + 0.8 * bumps)
    if p.stem == "bulbous":  # a vase-like body on the lower stem
        body = np.where(u < 0.55, np.sin(np.pi * np.clip(u / 0.55, 0, 1)) ** 0.7, 0.0)
        return rs + (0.55 * p.shade_radius * p.height - rs) * body
    return np.full_like(y, rs)


def _base(p: LampParams, hb: float) -> tuple[list[trimesh.Trimesh], float]:
    """Base parts and the height at which the revolved stem profile should start."""
    rb = p.base_radius * p.height
    if p.base == "square":
        slab = extrude_z(rounded_rect(2 * rb, 2 * rb, 0.2 * rb, quad_segs=6), 0.0, hb)
        slab.apply_transform(Z_TO_Y)
        return [slab], 0.5 * hb
    c = 0.3 * hb
    prof = np.vstack(
        [[[0.0, 0.0], [rb - c, 0.0]], arc(rb - c, c, c, -np.pi / 2, 0.0, 5)[1:], [[rb, hb - c]]]
        + [arc(rb - c, hb - c, c, 0.0, np.pi / 2, 5)[1:], [[0.0, hb]]]
    )
    return [revolve_y(prof, SECTIONS)], 0.5 * hb


def _table_lamp(p: LampParams) -> list[trimesh.Trimesh]:
    h = p.height
    hb = p.base_height * h
    parts, y_start = _base(p, hb)
    y1 = h - (0.05 * h if p.finial else 0.0)
    y0 = y1 - p.shade_height * h
    t = 0.025 * p.shade_radius * h
    y_top = y1 - 0.5 * t
    rs = p.stem_radius * h
    y_collar = hb + 0.03 * h
    y = np.linspace(y_collar, y_top, 60)
    prof = np.vstack(
        [
            [[0.0, y_start], [2.2 * rs, y_start], [2.2 * rs, y_collar]],
            np.column_stack([_stem_radius(p, y, y_collar, y0), y]),
            [[0.0, y_top]],
        ]
    )
    parts.append(revolve_y(prof, SECTIONS))
    parts.append(revolve_y(shade_profile(p, y0, y1), SECTIONS, phase=0.5))
    if p.finial:
        parts.append(
            creation.icosphere(2, radius=0.022 * h).apply_translation([0, y1 + 0.02 * h, 0])
        )
        parts.append(cylinder(0.008 * h, 0.05 * h, [0.0, y1, 0.0], axis="y", sections=12))
    if p.bulb:
        rbulb = 0.3 * min(p.shade_radius * h, 0.6 * p.shade_height * h)
        centre = [0.0, y0 + 0.45 * p.shade_height * h, 0.0]
        parts.append(creation.icosphere(3, radius=rbulb).apply_translation(centre))
    return parts


def _rod(a: np.ndarray, b: np.ndarray, radius: float) -> trimesh.Trimesh:
    return creation.cylinder(radius=radius, segment=np.array([a, b]), sections=16)


def _desk_lamp(p: LampParams) -> list[trimesh.Trimesh]:
    h = p.height
    hb = p.base_height * h
    parts, _ = _base(p, hb)
    ra = p.stem_radius * h
    rj = 2.0 * ra
    j0 = np.array([0.0, hb + 0.06 * h, 0.0])
    lean, up = np.radians(p.arm_lean), np.radians(p.arm_angle)
    j1 = j0 + 0.42 * h * np.array([-np.sin(lean), np.cos(lean), 0.0])
    j2 = j1 + 0.4 * h * np.array([np.cos(up), np.sin(up), 0.0])
    parts.append(cylinder(1.8 * ra, 0.07 * h, [0.0, hb + 0.025 * h, 0.0], axis="y", sections=24))
    parts += [_rod(j0, j1, ra), _rod(j1, j2, ra)]
    for j in (j0, j1, j2):
        parts.append(creation.icosphere(2, radius=rj).apply_translation(j))
    parts.append(cylinder(1.3 * rj, 3.2 * rj, j1, axis="z", sections=20))  # elbow knob
    ls = p.shade_height * h
    shade = [revolve_y(shade_profile(p, -ls, 0.0), SECTIONS, phase=0.5)]
    if p.bulb:
        rbulb = 0.3 * p.shade_radius * h
        shade.append(creation.icosphere(3, radius=rbulb).apply_translation([0, -0.55 * ls, 0]))
        shade.append(cylinder(0.5 * rbulb, 0.55 * ls, [0, -0.27 * ls, 0], axis="y", sections=16))
    tilt = tf.rotation_matrix(np.radians(p.head_tilt), [0.0, 0.0, 1.0])
    for part in shade:
        part.apply_transform(tf.translation_matrix(j2 + [0.0, 0.3 * rj, 0.0]) @ tilt)
    return parts + shade


def build_lamp(p: LampParams) -> trimesh.Trimesh:
    """Lamp solid, base centred on the y axis at y = 0 (cm); a desk lamp's head is at +x."""
    return union(_desk_lamp(p) if p.style == "desk" else _table_lamp(p))


def describe_lamp(p: LampParams) -> str:
    """Short caption of a lamp."""
    base = f"a {p.base} base"
    if p.style == "desk":
        shade = "cone-shaped" if p.shade == "cone" else "domed"
        return (
            f"a desk lamp with {base}, a jointed two-part metal arm and a {shade} shade "
            "tilted forward"
        )
    stem = {
        "straight": "a thin straight stem",
        "turned": "a turned stem with beads",
        "bulbous": "a round vase-shaped body",
    }[p.stem]
    shade = {
        "drum": "a wide drum shade",
        "empire": "a tapered empire shade",
        "dome": "a domed bell-shaped shade",
    }[p.shade]
    finial = " with a knob on top" if p.finial else ""
    return f"a table lamp with {base}, {stem} and {shade}{finial}"
