"""Open hollow vessels standing along +y: vases, and the shell profile cups share (cm).

As in ``open_vessels``, each body is one revolved profile: bottom centre, up the outer wall,
over the rim, down the inner wall to the centre of the inner floor. The outer wall is a
radius function r(y); the inner wall sits ``t * sqrt(1 + r'(y)^2)`` inside it, which keeps
the wall about ``t`` thick where it slopes. Flutes and facets are radial maps applied after
revolving (the same factor on the inner and outer wall, so walls never cross). Cups live
in ``cups``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.interpolate import PchipInterpolator

from tactbench.shapes.mesh_ops import arc, revolve_y, smoothstep

SECTIONS = 96
VASE_STYLES = ("baluster", "cylinder", "bud", "trumpet")


def _f(x: float) -> float:
    return round(float(x), 4)


def join_words(items: list[str]) -> str:
    """English list: "a", "a and b", "a, b and c"."""
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def shell_profile(
    radius: Callable[[np.ndarray], np.ndarray], y0: float, h: float, t: float, y_floor: float
) -> np.ndarray:
    """Outer wall r(y) for y0 <= y <= h, a round rim, inner wall down to ``y_floor``."""
    y = np.linspace(y0, h, 50)
    r = radius(y)
    outer = np.column_stack([r, y])
    yi = np.linspace(h, y_floor, 44)
    ri = radius(yi)
    slope = np.gradient(ri, yi)
    inner = np.column_stack([np.maximum(ri - t * np.sqrt(1 + slope**2), 0.25 * ri), yi])
    mid, half = 0.5 * (outer[-1, 0] + inner[0, 0]), 0.5 * (outer[-1, 0] - inner[0, 0])
    rim = arc(mid, h, half, 0.0, np.pi, 10)[1:-1]
    return np.vstack([outer, rim, inner, [[0.0, y_floor]]])


def radial_map(mesh: trimesh.Trimesh, factor: Callable) -> trimesh.Trimesh:
    """Scale every vertex's distance from the y axis by ``factor(theta, y)`` (in place)."""
    v = mesh.vertices.copy()
    f = factor(np.arctan2(v[:, 2], v[:, 0]), v[:, 1])
    v[:, 0] *= f
    v[:, 2] *= f
    mesh.vertices = v
    return mesh


# ----------------------------------------------------------------------------- vase


@dataclass(frozen=True)
class VaseParams:
    """Vase proportions (cm); radii are relative to the widest radius ``width * height``."""

    style: str  # one of VASE_STYLES
    height: float
    width: float  # widest radius / height
    base: float  # bottom radius / widest radius
    belly: float  # height of the widest point / height
    neck: float  # neck radius / widest radius
    flare: float  # lip radius / neck radius - 1
    foot: bool  # baluster: a pedestal foot
    flutes: int  # vertical flutes around the body (0: smooth)
    wall: float  # wall thickness / widest radius


def sample_vase(rng: np.random.Generator, variant: int) -> VaseParams:
    """Draw vase parameters; the style (baluster, cylinder, bud, trumpet) cycles."""
    style = VASE_STYLES[variant % len(VASE_STYLES)]
    height = {"baluster": (20, 40), "cylinder": (15, 35), "bud": (10, 20), "trumpet": (18, 35)}
    width = {
        "baluster": (0.18, 0.3),
        "cylinder": (0.1, 0.2),
        "bud": (0.18, 0.3),
        "trumpet": (0.2, 0.3),
    }
    neck = {
        "baluster": (0.35, 0.6),
        "cylinder": (0.9, 1.0),
        "bud": (0.15, 0.28),
        "trumpet": (0.3, 0.4),
    }
    return VaseParams(
        style=style,
        height=_f(rng.uniform(*height[style])),
        width=_f(rng.uniform(*width[style])),
        base=_f(rng.uniform(0.45, 0.75) if style != "cylinder" else rng.uniform(0.85, 1.0)),
        belly=_f(rng.uniform(0.3, 0.55) if style != "bud" else rng.uniform(0.15, 0.3)),
        neck=_f(rng.uniform(*neck[style])),
        flare=_f(rng.uniform(0.2, 0.7) if rng.random() < 0.8 else 0.0),
        foot=bool(style == "baluster" and rng.random() < 0.4),
        flutes=int(rng.choice([0, 0, 8, 10, 12])),
        wall=_f(rng.uniform(0.04, 0.07)),
    )


def _vase_radius(p: VaseParams) -> PchipInterpolator:
    R, h = p.width * p.height, p.height
    lip = p.neck * (1 + p.flare)
    knots = {
        "baluster": [(0, p.base), (p.belly, 1), (0.8, p.neck), (0.9, 1.03 * p.neck), (1, lip)],
        "cylinder": [(0, p.base), (0.5, 1), (1, 1 + 0.3 * p.flare)],
        "bud": [(0, p.base), (p.belly, 1), (p.belly + 0.25, p.neck), (0.9, p.neck), (1, lip)],
        "trumpet": [(0, 0.6), (0.08, 0.45), (0.35, p.neck), (0.75, 0.5 + 0.2 * p.flare), (1, 1)],
    }[p.style]
    ys, rs = np.array(knots, dtype=np.float64).T
    if p.foot:  # squeeze the body up and stand it on a narrow stem and a spreading foot
        ys = 0.15 + 0.85 * ys
        ys, rs = np.r_[0.0, 0.05, 0.12, ys], np.r_[0.65, 0.55, 0.3, rs]
    return PchipInterpolator(ys * h, rs * R)


def vase_profile(p: VaseParams) -> np.ndarray:
    """(N, 2) (radius, height) profile of a vase, bottom centre to inner floor centre."""
    h, R = p.height, p.width * p.height
    radius = _vase_radius(p)
    b = 0.04 * float(radius(0.0))
    floor = {"baluster": 0.06, "cylinder": 0.06, "bud": 0.1, "trumpet": 0.15}[p.style]
    y_floor = (floor + (0.15 if p.foot else 0.0)) * h
    prof = shell_profile(radius, b, h, p.wall * R, y_floor)
    return np.vstack([[[0.0, 0.0], [float(radius(0.0)) - b, 0.0]], prof])


def build_vase(p: VaseParams) -> trimesh.Trimesh:
    """Open vase shell, axis along +y, base at y = 0 (cm)."""
    mesh = revolve_y(vase_profile(p), SECTIONS, phase=0.5)
    if p.flutes:
        h, k = p.height, p.flutes
        depth = 0.04

        def flute(theta: np.ndarray, y: np.ndarray) -> np.ndarray:
            band = smoothstep((y - 0.08 * h) / (0.1 * h)) * smoothstep((0.9 * h - y) / (0.1 * h))
            return 1.0 - depth * band * 0.5 * (1 - np.cos(k * theta))

        radial_map(mesh, flute)
    return mesh


def describe_vase(p: VaseParams) -> str:
    """Short caption of a vase."""
    slim = 1.0 / (2 * p.width)  # height / widest diameter
    build = "tall slender" if slim > 2.6 else "tall" if slim > 1.6 else "short wide"
    if p.style == "bud":
        build = "small"
    shape = {
        "baluster": "round-bellied",
        "cylinder": "straight-sided cylindrical",
        "bud": "bulb-shaped bud",
        "trumpet": "trumpet-shaped",
    }[p.style]
    parts = ["a narrow neck"] if p.style in ("baluster", "bud") else []
    if p.style == "trumpet":
        parts.append("a wide flaring mouth")
    else:
        parts.append("a flared lip" if p.flare > 0.15 else "a plain rim")
    if p.flutes:
        parts.append("fluted sides")
    if p.foot:
        parts.append("a pedestal foot")
    elif p.style == "trumpet":
        parts.append("a round foot")
    return f"a {build} {shape} vase with {join_words(parts)}"
