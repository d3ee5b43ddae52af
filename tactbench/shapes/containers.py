"""Metal containers standing along +y: cans (revolved) and box-like tins (lofted), in cm.

A can is one revolved profile (bottom dome or seam, wall, neck or shoulder, top recess or
cap) from the bottom centre to the top centre. A tin is one loft of offset copies of a
rounded-rectangle footprint (width along x, depth along z): its profile gives the offset of
each ring from the body outline and its height, so bevels, the lid step and the top panel
are exact parallel offsets. Small parts (pull tab, spray nozzle, hinge) are unioned on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from tactbench.shapes.hollowware import join_words
from tactbench.shapes.loft import loft, rounded_rect_ring
from tactbench.shapes.mesh_ops import (
    Z_TO_Y,
    arc,
    box,
    cylinder,
    dedupe_polyline,
    extrude_z,
    revolve_y,
    rounded_rect,
    union,
)

SECTIONS = 96
CAN_STYLES = ("soda", "food", "spray")
TIN_STYLES = ("biscuit", "square", "mint", "oval")


def _f(x: float) -> float:
    return round(float(x), 4)


# ----------------------------------------------------------------------------- can


@dataclass(frozen=True)
class CanParams:
    """Can proportions (cm) and features."""

    style: str  # one of CAN_STYLES
    height: float
    aspect: float  # height / diameter
    neck: float  # soda: neck height / height; spray: dome height / height
    ribs: int  # food: number of rolled ribs around the wall (0: smooth)
    rib_depth: float  # / radius
    tab: bool  # soda: ring-pull tab on the lid
    cap: bool  # spray: a cap over the valve


def sample_can(rng: np.random.Generator, variant: int) -> CanParams:
    """Draw can parameters; the style (soda, food, spray) cycles with ``variant``."""
    style = CAN_STYLES[variant % len(CAN_STYLES)]
    height = {"soda": (9.0, 17.0), "food": (6.0, 15.0), "spray": (14.0, 24.0)}[style]
    aspect = {"soda": (1.5, 2.6), "food": (0.7, 1.5), "spray": (2.2, 3.4)}[style]
    return CanParams(
        style=style,
        height=_f(rng.uniform(*height)),
        aspect=_f(rng.uniform(*aspect)),
        neck=_f(rng.uniform(0.05, 0.1) if style != "spray" else rng.uniform(0.06, 0.12)),
        ribs=int(rng.choice([0, 3, 4, 5, 6, 8])) if style == "food" else 0,
        rib_depth=_f(rng.uniform(0.015, 0.035)),
        tab=bool(style == "soda" and rng.random() < 0.8),
        cap=bool(style == "spray" and rng.random() < 0.6),
    )


def can_profile(p: CanParams) -> np.ndarray:
    """(N, 2) (radius, height) outline of a can from the bottom centre to the top centre."""
    h = p.height
    r = h / (2 * p.aspect)
    pts: list[np.ndarray] = []
    if p.style == "food":  # flat recessed bottom inside a rolled seam, ribbed wall
        s = 0.035 * r  # seam bead radius
        pts.append(np.array([[0.0, 0.03 * h], [r - 2 * s, 0.03 * h], [r - 2 * s, 0.5 * s]]))
        pts.append(arc(r - s, 0.5 * s, s, np.pi, 2 * np.pi, 8)[1:])
        pts.append(arc(r - s, 2 * s, s, -np.pi / 2, np.pi / 2, 8))
        y0, y1 = 4 * s + 0.06 * h, h - 4 * s - 0.06 * h
        y = np.linspace(3 * s, h - 3 * s, 80)
        t = np.clip((y - y0) / (y1 - y0), 0.0, 1.0)
        wall = np.full_like(y, r - s)
        if p.ribs > 0:
            rib = 0.5 * (1 - np.cos(2 * np.pi * p.ribs * t)) * ((y > y0) & (y < y1))
            wall = wall - p.rib_depth * r * rib
        pts.append(np.column_stack([wall, y]))
        pts.append(arc(r - s, h - 2 * s, s, -np.pi / 2, np.pi / 2, 8)[1:])
        pts.append(arc(r - s, h - 0.5 * s, s, 0.0, np.pi, 8)[1:])
        pts.append(np.array([[r - 2 * s, h - 0.03 * h], [0.0, h - 0.03 * h]]))
        return np.vstack(pts)
    # soda and spray: a domed bottom standing on a foot ring of radius rho
    rf, rho = 0.72 * r, 0.03 * h
    dome = 0.08 * h if p.style == "soda" else 0.05 * h
    th = np.linspace(0.0, 1.0, 10)
    pts.append(np.column_stack([(rf - rho) * th, rho + (dome - rho) * (1 - th**2)]))
    pts.append(arc(rf, rho, rho, np.pi, 1.5 * np.pi, 6)[1:])
    yb = np.linspace(0.0, 0.09 * h, 9)[1:]
    pts.append(np.column_stack([rf + (r - rf) * np.sin(0.5 * np.pi * (yb / (0.09 * h))), yb]))
    if p.style == "soda":
        y_neck = h * (1 - p.neck) - 0.03 * h
        rt = 0.82 * r
        bead = 0.012 * h
        pts.append(np.array([[r, y_neck]]))
        u = np.linspace(0.0, 1.0, 12)[1:]
        y_rim = h - 2 * bead
        pts.append(
            np.column_stack([r - (r - rt) * (3 * u**2 - 2 * u**3), y_neck + u * (y_rim - y_neck)])
        )
        pts.append(arc(rt - bead, y_rim + bead, bead, 0.0, np.pi, 8)[1:])
        pts.append(np.array([[rt - 2 * bead, h - 0.06 * h], [0.0, h - 0.06 * h]]))
        return np.vstack(pts)
    # spray: straight body, seam, then either a cap or a domed top with a valve button
    bead = 0.012 * h
    y_seam = 0.82 * h if p.cap else h - bead - p.neck * h - 0.08 * h
    pts.append(np.array([[r, y_seam - bead]]))
    pts.append(arc(r, y_seam, bead, -np.pi / 2, np.pi / 2, 8)[1:])
    if p.cap:
        rc, c = 0.94 * r, 0.2 * r
        pts.append(np.array([[rc, y_seam + bead], [rc, h - c]]))
        pts.append(arc(rc - c, h - c, c, 0.0, np.pi / 2, 8)[1:])
        pts.append(np.array([[0.0, h]]))
        return np.vstack(pts)
    rv = 0.3 * r  # valve cup
    dome_h = p.neck * h
    th = np.linspace(0.0, np.pi / 2, 14)[1:]
    pts.append(
        np.column_stack([rv + (0.96 * r - rv) * np.cos(th), y_seam + bead + dome_h * np.sin(th)])
    )
    y_v = y_seam + bead + dome_h
    rb = 0.42 * rv
    pts.append(np.array([[rv, y_v + 0.015 * h], [rb, y_v + 0.015 * h], [rb, h - 0.01 * h]]))
    pts.append(arc(rb - 0.01 * h, h - 0.01 * h, 0.01 * h, 0.0, np.pi / 2, 5)[1:])
    pts.append(np.array([[0.0, h]]))
    return np.vstack(pts)


def build_can(p: CanParams) -> trimesh.Trimesh:
    """Closed can solid, axis along +y, base at y = 0 (cm); the tab or nozzle points to +x."""
    h = p.height
    r = h / (2 * p.aspect)
    body = revolve_y(can_profile(p), SECTIONS, phase=0.5)
    parts = [body]
    if p.tab:
        y_lid = h - 0.06 * h
        rt = 0.82 * r - 0.024 * h
        tab = rounded_rect(0.75 * rt, 0.42 * rt, 0.2 * rt, cx=0.25 * rt, quad_segs=4)
        tab = tab.difference(rounded_rect(0.28 * rt, 0.2 * rt, 0.09 * rt, cx=0.4 * rt, quad_segs=4))
        plate = extrude_z(tab, 0.0, 0.018 * h)
        plate.apply_transform(Z_TO_Y)
        plate.apply_translation([0.0, y_lid - 0.006 * h, 0.0])
        rivet = cylinder(0.07 * rt, 0.03 * h, [0.0, y_lid, 0.0], axis="y", sections=16)
        parts += [plate, rivet]
    if p.style == "spray" and not p.cap:
        rb = 0.42 * 0.3 * r
        parts.append(box((1.6 * rb, 0.03 * h, 0.5 * rb), [0.9 * rb, h - 0.035 * h, 0.0]))
    return union(parts) if len(parts) > 1 else body


def describe_can(p: CanParams) -> str:
    """Short caption of a can."""
    if p.style == "soda":
        build = "tall slim" if p.aspect > 2.1 else "standard"
        tab = " and a ring-pull tab on top" if p.tab else " and a flat lid"
        return f"a {build} drinks can with a narrowed neck{tab}"
    if p.style == "food":
        build = "tall" if p.aspect > 1.2 else "squat" if p.aspect < 0.95 else "medium"
        ribs = f"{p.ribs} ribs around the sides" if p.ribs else "smooth sides"
        return f"a {build} food can with {ribs} and rolled rims at top and bottom"
    top = "a round cap on top" if p.cap else "a domed top and a push-button nozzle"
    return f"a {'slim' if p.aspect > 2.8 else 'tall'} spray can with {top}"


# ----------------------------------------------------------------------------- tin


@dataclass(frozen=True)
class TinParams:
    """Box-like tin proportions (cm) and lid features."""

    style: str  # one of TIN_STYLES
    width: float  # along x
    depth_ratio: float  # depth (z) / width
    height_ratio: float  # height / width
    corner: float  # corner radius / half the depth (1: stadium)
    lid_fraction: float  # lid height / height
    overhang: float  # how far the lid stands out of the body / height
    panel: str  # "flat" | "raised" | "sunken" top panel
    hinge: bool
    bead: bool  # a rolled band around the body


def sample_tin(rng: np.random.Generator, variant: int) -> TinParams:
    """Draw tin parameters; the style (biscuit, square, mint, oval) cycles with ``variant``."""
    style = TIN_STYLES[variant % len(TIN_STYLES)]
    width = {"biscuit": (18, 28), "square": (9, 16), "mint": (6, 10), "oval": (12, 24)}[style]
    depth = {
        "biscuit": (0.55, 0.8),
        "square": (0.92, 1.0),
        "mint": (0.55, 0.7),
        "oval": (0.5, 0.75),
    }
    height = {
        "biscuit": (0.25, 0.45),
        "square": (0.5, 1.1),
        "mint": (0.18, 0.28),
        "oval": (0.25, 0.5),
    }
    corner = {"biscuit": (0.1, 0.45), "square": (0.08, 0.3), "mint": (0.3, 0.6), "oval": (1.0, 1.0)}
    return TinParams(
        style=style,
        width=_f(rng.uniform(*width)),
        depth_ratio=_f(rng.uniform(*depth[style])),
        height_ratio=_f(rng.uniform(*height[style])),
        corner=_f(rng.uniform(*corner[style])),
        lid_fraction=_f(rng.uniform(0.12, 0.3) if style != "mint" else rng.uniform(0.3, 0.45)),
        overhang=_f(rng.uniform(0.015, 0.04)),
        panel=str(rng.choice(["flat", "raised", "sunken"])),
        hinge=bool(style == "mint" and rng.random() < 0.7),
        bead=bool(style != "mint" and rng.random() < 0.4),
    )


def tin_profile(p: TinParams) -> np.ndarray:
    """(N, 2) (outward offset from the body outline, height) profile of a tin, bottom to top."""
    w = p.width
    h = p.height_ratio * w
    d = p.depth_ratio * w
    bb = 0.05 * min(h, d / 2)  # bottom bevel
    g = p.overhang * h + 0.004 * w  # lid step
    e = min(0.08 * min(h, d), 0.6 * p.lid_fraction * h)  # lid edge radius
    y_lid = h * (1 - p.lid_fraction)
    pts = [arc(-bb, bb, bb, -np.pi / 2, 0.0, 8)]
    if p.bead:
        yb = 0.5 * y_lid
        pts.append(arc(0.0, yb, 0.5 * g, -np.pi / 2, np.pi / 2, 9))
    pts.append(np.array([[0.0, y_lid - 0.2 * g], [0.5 * g, y_lid], [g, y_lid + 0.5 * g]]))
    pts.append(arc(g - e, h - e, e, 0.0, np.pi / 2, 10))
    inset, step = 0.08 * min(w, d) + g, 0.006 * min(w, d) + 0.01 * h
    if p.panel == "raised":
        pts.append(np.array([[-inset, h], [-inset - step, h + step]]))
    elif p.panel == "sunken":
        pts.append(np.array([[-inset, h], [-inset - step, h - step]]))
    return np.vstack(pts)


def build_tin(p: TinParams) -> trimesh.Trimesh:
    """Closed tin solid, footprint in x-z centred at 0, base at y = 0 (cm); hinge at -z."""
    w = p.width
    h = p.height_ratio * w
    hx, hz = w / 2, p.depth_ratio * w / 2
    rc = p.corner * hz
    rings = []
    for off, y in dedupe_polyline(tin_profile(p)):
        ring = rounded_rect_ring(hx + off, hz + off, max(rc + off, 0.3 * rc), 12)
        rings.append(np.column_stack([ring[:, 0], np.full(len(ring), y), ring[:, 1]]))
    body = loft(np.asarray(rings))
    if not p.hinge:
        return body
    g = p.overhang * h + 0.004 * w
    y_lid = h * (1 - p.lid_fraction)
    rh = max(1.2 * g, 0.05 * h)
    hinge = cylinder(rh, 0.55 * w, [0.0, y_lid, -hz - 0.3 * g], axis="x", sections=20)
    return union([body, hinge])


def describe_tin(p: TinParams) -> str:
    """Short caption of a tin."""
    parts = []
    if p.style == "mint":
        parts.append("a hinged lid" if p.hinge else "a slip-on lid")
    else:
        parts.append(f"a {'deep' if p.lid_fraction > 0.22 else 'shallow'} slip-on lid")
    if p.panel != "flat":
        parts.append(f"a {p.panel} top panel")
    if p.bead:
        parts.append("a rolled band around the middle")
    if p.style == "mint":
        return f"a small flat rounded mint tin with {join_words(parts)}"
    shape = {
        "biscuit": "rectangular biscuit",
        "square": "tall square tea" if p.height_ratio > 0.75 else "square",
        "oval": "oval",
    }[p.style]
    size = "large " if p.width > 20 else ""
    article = "an" if (size + shape)[0] in "aeiou" else "a"
    return f"{article} {size}{shape} tin with {join_words(parts)}"
