"""Procedural categories of the open-world set only (teapot, bucket, wine glass, hammer), in cm.

No learned model of tactbench trains on these (``OPEN_CATEGORIES`` is outside
``PRIOR_CATEGORIES``; ``tests/shapes/test_open_world.py`` checks every training entry point):
they exist so that ``open-v1`` holds kinds of object no prior or baseline has seen. Teapots,
buckets and wine glasses stand along +y; a hammer lies with its handle along +y and its head
along x (it "stands" on the handle's end, as a tool is hung).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from tactbench.shapes.hollowware import shell_profile
from tactbench.shapes.mesh_ops import (
    arc,
    box,
    cylinder,
    difference,
    ellipse,
    revolve_y,
    rounded_rect,
    sweep_loop,
    union,
)

SECTIONS = 96
TEAPOT_STYLES = ("round", "tall", "squat")
BUCKET_STYLES = ("pail", "tub")
GLASS_STYLES = ("wine", "flute", "coupe")
HAMMER_STYLES = ("claw", "sledge", "mallet")


def _f(x: float) -> float:
    return round(float(x), 4)


# ----------------------------------------------------------------------------- teapot


@dataclass(frozen=True)
class TeapotParams:
    """Teapot proportions (cm): body, lid knob, spout and handle."""

    style: str
    height: float  # body height
    aspect: float  # body height / body diameter
    spout: float  # spout length / height
    spout_angle: float  # degrees above horizontal
    knob: float  # knob radius / body radius


def sample_teapot(rng: np.random.Generator, variant: int) -> TeapotParams:
    """Draw teapot parameters; the body style cycles with ``variant``."""
    style = TEAPOT_STYLES[variant % len(TEAPOT_STYLES)]
    aspect = {"round": (0.7, 0.9), "tall": (1.0, 1.3), "squat": (0.5, 0.65)}[style]
    return TeapotParams(style, _f(rng.uniform(10.0, 16.0)), _f(rng.uniform(*aspect)),
                        _f(rng.uniform(0.45, 0.7)), _f(rng.uniform(25.0, 50.0)),
                        _f(rng.uniform(0.1, 0.18)))


def _teapot_radius(p: TeapotParams, y: np.ndarray) -> np.ndarray:
    r = p.height / (2 * p.aspect)
    s = np.clip(y / p.height, 0.0, 1.0)
    return r * (0.62 + 0.38 * np.sin(np.pi * (0.15 + 0.75 * s)) ** 0.8)


def _spout(p: TeapotParams) -> trimesh.Trimesh:
    """A truncated cone from inside the body's lower part, tilted ``spout_angle`` up along +x."""
    h = p.height
    length = p.spout * h
    cone = trimesh.creation.cone(radius=0.16 * h, height=length * 1.6, sections=32)
    z0 = float(cone.bounds[0, 2])
    cutter = box([10 * length, 10 * length, 10 * length], [0.0, 0.0, z0 + length + 5 * length])
    spout = difference(cone, [cutter])
    a = np.radians(p.spout_angle)
    spout.apply_transform(trimesh.geometry.align_vectors([0.0, 0.0, 1.0],
                                                         [np.cos(a), np.sin(a), 0.0]))
    y0 = 0.35 * h
    spout.apply_translation([float(_teapot_radius(p, np.array([y0]))[0]) * 0.6, y0, 0.0])
    return spout


def build_teapot(p: TeapotParams) -> trimesh.Trimesh:
    """Closed teapot body with knob, a tapered spout on +x and a looped handle on -x."""
    h = p.height
    ys = np.linspace(0.0, h, 48)
    r = _teapot_radius(p, ys)
    rk = p.knob * float(r.max())
    lid = h + 0.03 * h
    profile = np.vstack([[[0.0, 0.0]], np.column_stack([r, ys]),
                         [[0.55 * r[-1], lid], [0.3 * rk, lid + 0.3 * rk]],
                         arc(0.0, lid + 1.1 * rk, rk, -np.pi / 2 + 0.6, np.pi / 2, 8)])
    body = revolve_y(profile, SECTIONS, phase=0.5)
    rx = float(r.max())
    tr = 0.05 * h
    th = np.linspace(0.0, 2 * np.pi, 80, endpoint=False)
    path = np.column_stack([-0.75 * rx - 0.22 * h * np.cos(th), 0.55 * h + 0.28 * h * np.sin(th),
                            np.zeros_like(th)])
    handle = sweep_loop(ellipse(0.0, 0.0, tr, 1.3 * tr, quad_segs=4), path)
    core = revolve_y(np.vstack([[[0.0, -0.1 * h]], np.column_stack([0.97 * r, ys]),
                                [[0.0, 1.05 * h]]]), 64, phase=0.5)
    return union([body, difference(handle, [core]), _spout(p)])


def describe_teapot(p: TeapotParams) -> str:
    return f"a {p.style} teapot with a spout and a looped handle"


# ----------------------------------------------------------------------------- bucket


@dataclass(frozen=True)
class BucketParams:
    """Bucket proportions (cm): an open tapered shell with a rim bead and side lugs."""

    style: str
    height: float
    aspect: float  # height / rim diameter
    taper: float  # base radius / rim radius
    wall: float  # wall thickness / rim radius


def sample_bucket(rng: np.random.Generator, variant: int) -> BucketParams:
    """Draw bucket parameters; pail (tall) and tub (low and wide) alternate with ``variant``."""
    style = BUCKET_STYLES[variant % len(BUCKET_STYLES)]
    aspect = {"pail": (0.9, 1.2), "tub": (0.45, 0.65)}[style]
    return BucketParams(style, _f(rng.uniform(12.0, 26.0)), _f(rng.uniform(*aspect)),
                        _f(rng.uniform(0.7, 0.88)), _f(rng.uniform(0.04, 0.07)))


def build_bucket(p: BucketParams) -> trimesh.Trimesh:
    """Open bucket along +y with two handle lugs at +-x below the rim."""
    h = p.height
    rr = h / (2 * p.aspect)

    def radius(y: np.ndarray) -> np.ndarray:
        return rr * (p.taper + (1 - p.taper) * np.clip(y / h, 0.0, 1.0))

    t = p.wall * rr
    shell = revolve_y(np.vstack([[[0.0, 0.0]], shell_profile(radius, 0.0, h, t, 0.6 * t)]),
                      SECTIONS, phase=0.5)
    ring = arc(rr - 0.2 * t, 0.95 * h, 1.1 * t, 0.0, 2 * np.pi, 17)
    bead = revolve_y(np.vstack([ring[:-1], ring[:1]]), SECTIONS, phase=0.5)
    lugs = [cylinder(1.4 * t, 3 * t, [s * (rr + 0.8 * t), 0.85 * h, 0.0], "x", 24)
            for s in (-1.0, 1.0)]
    return union([shell, bead, *lugs])


def describe_bucket(p: BucketParams) -> str:
    return f"an open {p.style} bucket with a rolled rim and two handle lugs"


# ----------------------------------------------------------------------------- wine glass


@dataclass(frozen=True)
class GlassParams:
    """Stemmed glass proportions (cm): foot, stem and an open bowl."""

    style: str
    height: float
    bowl: float  # bowl height / height
    width: float  # bowl diameter / bowl height
    foot: float  # foot radius / bowl radius


def sample_glass(rng: np.random.Generator, variant: int) -> GlassParams:
    """Draw glass parameters; wine, flute and coupe cycle with ``variant``."""
    style = GLASS_STYLES[variant % len(GLASS_STYLES)]
    width = {"wine": (0.75, 0.95), "flute": (0.4, 0.5), "coupe": (1.8, 2.4)}[style]
    bowl = {"wine": (0.45, 0.55), "flute": (0.55, 0.65), "coupe": (0.3, 0.4)}[style]
    return GlassParams(style, _f(rng.uniform(14.0, 22.0)), _f(rng.uniform(*bowl)),
                       _f(rng.uniform(*width)), _f(rng.uniform(0.7, 1.0)))


def build_glass(p: GlassParams) -> trimesh.Trimesh:
    """Stemmed glass along +y: a foot disc, a stem and an open bowl (wall 3 % of the bowl)."""
    h = p.height
    hb = p.bowl * h
    rb = 0.5 * p.width * hb
    y0 = h - hb
    rs = max(0.035 * rb, 0.25)

    def radius(y: np.ndarray) -> np.ndarray:
        s = np.clip((y - y0) / hb, 0.0, 1.0)
        shape = {"wine": np.sin(0.5 * np.pi * s) ** 0.6 * (1 - 0.15 * s ** 3),
                 "flute": np.sin(0.5 * np.pi * np.minimum(3 * s, 1.0)) * (0.85 + 0.15 * s),
                 "coupe": np.sin(0.5 * np.pi * s) ** 0.4}[p.style]
        return np.maximum(rb * shape, rs)

    t = max(0.03 * rb, 0.15)
    bowl = shell_profile(radius, y0, h, t, y0 + 0.5 * t)
    rf = p.foot * rb
    ft = max(0.04 * h, 0.3)
    foot = np.array([[0.0, 0.0], [rf, 0.0], [rf, 0.4 * ft], [rs * 1.6, ft], [rs, 1.5 * ft],
                     [rs, y0 - 0.5 * t]])
    return revolve_y(np.vstack([foot, bowl]), SECTIONS, phase=0.5)


def describe_glass(p: GlassParams) -> str:
    return f"a {p.style} glass on a stem and foot"


# ----------------------------------------------------------------------------- hammer


@dataclass(frozen=True)
class HammerParams:
    """Hammer proportions (cm): a handle along +y and a head along x."""

    style: str
    length: float  # handle length
    head: float  # head length / handle length
    head_size: float  # head cross-section / head length
    grip: float  # handle thickness / handle length


def sample_hammer(rng: np.random.Generator, variant: int) -> HammerParams:
    """Draw hammer parameters; claw, sledge and mallet cycle with ``variant``."""
    style = HAMMER_STYLES[variant % len(HAMMER_STYLES)]
    head = {"claw": (0.33, 0.4), "sledge": (0.35, 0.45), "mallet": (0.3, 0.38)}[style]
    size = {"claw": (0.2, 0.26), "sledge": (0.3, 0.38), "mallet": (0.45, 0.6)}[style]
    return HammerParams(style, _f(rng.uniform(25.0, 35.0)), _f(rng.uniform(*head)),
                        _f(rng.uniform(*size)), _f(rng.uniform(0.08, 0.11)))


def build_hammer(p: HammerParams) -> trimesh.Trimesh:
    """Handle (rounded-rectangle section, wider at the grip) along +y, head across x at the top."""
    hl = p.head * p.length
    s = p.head_size * hl
    g = p.grip * p.length
    grip = revolve_y(np.array([[0.0, 0.0], [0.5 * g, 0.0], [0.55 * g, 0.3 * p.length],
                               [0.4 * g, p.length], [0.0, p.length]]), 32)
    top = p.length + 0.5 * s
    if p.style == "mallet":
        head = cylinder(0.5 * s, hl, [0.0, top - 0.1 * s, 0.0], "x", 48)
        return union([grip, head])
    head = box([0.55 * hl, s, s], [0.2 * hl, top - 0.1 * s, 0.0])
    face = cylinder(0.55 * s, 0.3 * hl, [0.55 * hl - 0.3 * hl / 2 + 0.2 * hl, top - 0.1 * s, 0.0],
                    "x", 48)
    parts = [grip, head, face]
    if p.style == "claw":
        claw = trimesh.creation.extrude_polygon(
            rounded_rect(0.45 * hl, 0.5 * s, 0.2 * s, quad_segs=3), 0.8 * s)
        claw.apply_translation([-0.25 * hl, top - 0.1 * s - 0.25 * s, -0.4 * s])
        parts.append(claw)
    else:  # sledge: a second face
        parts.append(cylinder(0.55 * s, 0.3 * hl, [-0.2 * hl, top - 0.1 * s, 0.0], "x", 48))
    return union(parts)


def describe_hammer(p: HammerParams) -> str:
    return f"a {p.style} hammer with a wooden handle"
