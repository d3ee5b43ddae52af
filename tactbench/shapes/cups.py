"""Cups standing along +y, open on top: paper/plastic cups, tumblers and teacups (cm).

Each body is one revolved shell profile (see ``hollowware``): a paper cup has a thin
tapered wall, a rolled rim and a bottom panel recessed inside a skirt; a tumbler a thick
base and optional flat facets (a radial map after revolving); a teacup a round bowl on a
hollow foot ring and, usually, a small ear-shaped handle on +x, swept as a closed loop, cut
back to the middle of the wall and unioned on (genus 1).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import trimesh

from tactbench.shapes.hollowware import radial_map, shell_profile
from tactbench.shapes.mesh_ops import (
    arc,
    difference,
    ellipse,
    revolve_y,
    smoothstep,
    sweep_loop,
    union,
)

SECTIONS = 96
CUP_STYLES = ("paper", "tumbler", "teacup")


def _f(x: float) -> float:
    return round(float(x), 4)


# ----------------------------------------------------------------------------- cup


@dataclass(frozen=True)
class CupParams:
    """Cup proportions (cm) and features."""

    style: str  # one of CUP_STYLES
    height: float
    aspect: float  # height / rim diameter
    base_ratio: float  # bottom radius / rim radius
    wall: float  # wall thickness / rim radius
    floor: float  # floor thickness / height
    ribs: int  # paper style: ridges around the wall (> 0: a plastic cup)
    facets: int  # tumbler: flat facets around the wall (0: round)
    curve: float  # teacup: exponent of the bowl curve (larger: rounder bottom)
    flare: float  # teacup: outward lip flare / rim radius
    handle: bool  # teacup: a small loop handle on +x


def sample_cup(rng: np.random.Generator, variant: int) -> CupParams:
    """Draw cup parameters; the style (paper, tumbler, teacup) cycles with ``variant``."""
    style = CUP_STYLES[variant % len(CUP_STYLES)]
    height = {"paper": (7.0, 14.0), "tumbler": (7.0, 15.0), "teacup": (4.5, 7.5)}[style]
    aspect = {"paper": (0.95, 1.5), "tumbler": (0.9, 1.7), "teacup": (0.5, 0.75)}[style]
    base = {"paper": (0.6, 0.78), "tumbler": (0.78, 1.0), "teacup": (0.35, 0.5)}[style]
    wall = {"paper": (0.02, 0.03), "tumbler": (0.06, 0.1), "teacup": (0.04, 0.06)}[style]
    floor = {"paper": (0.0, 0.0), "tumbler": (0.1, 0.25), "teacup": (0.06, 0.1)}[style]
    return CupParams(
        style=style,
        height=_f(rng.uniform(*height)),
        aspect=_f(rng.uniform(*aspect)),
        base_ratio=_f(rng.uniform(*base)),
        wall=_f(rng.uniform(*wall)),
        floor=_f(rng.uniform(*floor)),
        ribs=int(rng.choice([0, 0, 2, 3, 4])) if style == "paper" else 0,
        facets=int(rng.choice([0, 6, 8, 12])) if style == "tumbler" else 0,
        curve=_f(rng.uniform(1.8, 3.2)),
        flare=_f(rng.uniform(0.0, 0.06)),
        handle=bool(style == "teacup" and rng.random() < 0.75),
    )


def _cup_radius(p: CupParams) -> tuple[Callable[[np.ndarray], np.ndarray], float]:
    """Outer wall radius r(y) and the height of the bottom of the wall (foot or skirt top)."""
    h, rr = p.height, p.height / (2 * p.aspect)
    rb = p.base_ratio * rr
    if p.style == "teacup":
        fh = 0.1 * h
        r0 = 1.08 * rb

        def teacup(y: np.ndarray) -> np.ndarray:
            s = np.clip((y - fh) / (h - fh), 0.0, 1.0)
            bowl = r0 + (rr - r0) * (1 - (1 - s) ** p.curve)
            return bowl + p.flare * rr * smoothstep((s - 0.8) / 0.2)

        return teacup, fh

    def straight(y: np.ndarray) -> np.ndarray:
        s = np.clip(y / h, 0.0, 1.0)
        r = rb + (rr - rb) * s
        for i in range(p.ribs):  # smooth ridges in the upper half
            r = r + 0.012 * rr * np.exp(-(((s - 0.6 - 0.08 * i) / 0.015) ** 2))
        return r

    return straight, 0.0


def cup_profile(p: CupParams) -> np.ndarray:
    """(N, 2) (radius, height) profile of a cup, bottom centre to inner floor centre."""
    h, rr = p.height, p.height / (2 * p.aspect)
    t = p.wall * rr
    radius, fh = _cup_radius(p)
    r0 = float(radius(np.array([fh]))[0])
    if p.style == "paper":  # thin wall, recessed bottom panel inside a skirt, rolled rim
        ys, rho = 0.06 * h, max(1.5 * t, 0.025 * rr)
        y_floor = ys + max(1.5 * t, 0.01 * h)
        pts = [np.array([[0.0, ys], [r0 - 1.5 * t, ys], [r0 - 1.5 * t, 0.0]])]
        y = np.linspace(0.0, h - 2 * rho, 50)
        pts.append(np.column_stack([radius(y), y]))
        cx = rr + 0.3 * rho
        pts.append(arc(cx, h - rho, rho, -np.pi / 2, np.pi, 14))
        yi = np.linspace(h - rho, y_floor, 44)
        slope = np.gradient(radius(yi), yi)
        ri = np.minimum(radius(yi) - t * np.sqrt(1 + slope**2), cx - 1.05 * rho)
        pts += [np.column_stack([ri, yi]), np.array([[0.0, y_floor]])]
        return np.vstack(pts)
    if p.style == "tumbler":  # thick flat base with a rounded bottom edge
        c = 0.06 * rr
        y_floor = p.floor * h
        pts = [np.array([[0.0, 0.0]]), arc(r0 - c, c, c, -np.pi / 2, 0.0, 7)[:-1]]
        pts.append(shell_profile(radius, c, h, t, y_floor))
        return np.vstack(pts)
    # teacup: hollow foot ring under a round bowl
    rf, fw = r0 / 1.08, 0.12 * r0
    y_floor = fh + p.floor * h
    pts = [np.array([[0.0, 0.5 * fh], [rf - fw, 0.5 * fh], [rf - fw, 0.0], [rf, 0.0]])]
    pts.append(np.array([[rf, 0.7 * fh]]))
    pts.append(shell_profile(radius, fh, h, t, y_floor))
    return np.vstack(pts)


def _teacup_handle(p: CupParams, radius: Callable) -> trimesh.Trimesh:
    h = p.height
    tr = 0.05 * h
    cy, a, b = 0.58 * h, 0.27 * h, 0.24 * h
    cx = float(radius(np.array([cy]))[0]) + 0.35 * a
    th = np.linspace(0.0, 2 * np.pi, 72, endpoint=False)
    x = np.cos(th) * (1.0 + 0.25 * np.sin(th))  # wider at the top, like an ear
    path = np.column_stack([cx + a * x, cy + b * np.sin(th), np.zeros_like(th)])
    return sweep_loop(ellipse(0.0, 0.0, 0.8 * tr, 1.1 * tr, quad_segs=5), path)


def build_cup(p: CupParams) -> trimesh.Trimesh:
    """Open cup shell, axis along +y, base at y = 0 (cm); a teacup handle sits on +x."""
    body = revolve_y(cup_profile(p), SECTIONS, phase=0.5)
    if p.facets:
        k = p.facets
        v = body.vertices
        ring = np.hypot(v[:, 0], v[:, 2]) > 1e-9
        theta0 = float(np.min(np.mod(np.arctan2(v[ring, 2], v[ring, 0]), 2 * np.pi / SECTIONS)))

        def facet(theta: np.ndarray, y: np.ndarray) -> np.ndarray:
            psi = np.mod(theta - theta0, 2 * np.pi / k)
            return np.cos(np.pi / k) / np.cos(psi - np.pi / k)

        radial_map(body, facet)
    if not p.handle:
        return body
    radius, _ = _cup_radius(p)
    h, t = p.height, p.wall * p.height / (2 * p.aspect)
    yc = np.linspace(0.1 * h, 1.05 * h, 24)
    core = revolve_y(
        np.vstack([[0.0, yc[0]], np.column_stack([radius(yc) - t / 2, yc]), [0.0, yc[-1]]]),
        64,
        phase=0.5,
    )
    return union([body, difference(_teacup_handle(p, radius), [core])])


def describe_cup(p: CupParams) -> str:
    """Short caption of a cup."""
    build = "tall " if p.aspect > 1.3 else "short " if p.aspect < 1.0 else ""
    if p.style == "paper":
        if p.ribs:
            return f"a {build}tapered plastic cup with ridges around the top and a rolled rim"
        return f"a {build}tapered paper cup with a rolled rim and a recessed bottom"
    if p.style == "tumbler":
        wall = "straight-sided" if p.base_ratio > 0.92 else "slightly tapered"
        facets = f" with {p.facets} flat facets and" if p.facets else " with"
        base = "very thick" if p.floor > 0.18 else "thick"
        return f"a {build}{wall} tumbler cup{facets} a {base} heavy base"
    shape = "deep round" if p.curve > 2.5 else "wide open"
    handle = ", with a small loop handle" if p.handle else ", without a handle"
    lip = " with a flared lip" if p.flare > 0.03 else ""
    return f"a {shape} teacup{lip} on a foot ring{handle}"
