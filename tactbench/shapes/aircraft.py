"""Airplanes: revolved fuselage, lofted airfoil wings and tail, engines or a propeller (cm).

Axes: the fuselage lies along z with the nose at +z (like the camera's lens), the wings span
x and the fin points up along +y. The fuselage is a surface of revolution whose tail cone is
swept up; wings, stabilisers and fins are lofts of NACA-00xx sections (``loft``), each wing
one piece from tip to tip through the fuselage. Airliners hang engine nacelles on pylons
under the wings; light planes have a spinner and propeller blades (and struts under a high
wing); fighters and gliders have a canopy bubble.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from trimesh import creation
from trimesh import transformations as tf

from tactbench.shapes.loft import airfoil_ring, loft
from tactbench.shapes.mesh_ops import Y_TO_Z, box, revolve_y, union

STYLES = ("airliner", "light", "fighter", "glider")
_RANGES = {  # fuselage radius / length, span / length, root chord / length, taper, sweep
    "airliner": ((0.045, 0.06), (0.9, 1.1), (0.16, 0.22), (0.25, 0.4), (25.0, 35.0)),
    "light": ((0.06, 0.075), (1.15, 1.4), (0.13, 0.17), (0.6, 1.0), (0.0, 5.0)),
    "fighter": ((0.045, 0.06), (0.55, 0.75), (0.4, 0.5), (0.05, 0.2), (40.0, 58.0)),
    "glider": ((0.03, 0.04), (2.0, 2.6), (0.08, 0.1), (0.35, 0.5), (0.0, 3.0)),
}


def _f(x: float) -> float:
    return round(float(x), 4)


@dataclass(frozen=True)
class AirplaneParams:
    """Airplane proportions (cm, relative to the fuselage ``length``) and features."""

    style: str  # one of STYLES
    length: float
    radius: float  # fuselage radius / length
    span: float  # wing span / length
    chord: float  # wing root chord / length
    taper: float  # wing tip chord / root chord
    sweep: float  # leading-edge sweep (degrees)
    dihedral: float  # degrees
    wing_pos: str  # "low" | "mid" | "high"
    tail: str  # "conventional" | "t-tail" | "twin"
    stabiliser: bool  # horizontal tail (False: tailless delta)
    engines: int  # airliner: nacelles under the wings
    blades: int  # light plane: propeller blades
    struts: bool  # light plane with a high wing: wing struts


def sample_airplane(rng: np.random.Generator, variant: int) -> AirplaneParams:
    """Draw airplane parameters; the style (airliner, light, fighter, glider) cycles."""
    style = STYLES[variant % len(STYLES)]
    rad, span, chord, taper, sweep = (rng.uniform(*r) for r in _RANGES[style])
    wing_pos = {
        "airliner": "low",
        "light": str(rng.choice(["high", "low"])),
        "fighter": "mid",
        "glider": str(rng.choice(["high", "mid"])),
    }[style]
    tail = {
        "airliner": str(rng.choice(["conventional", "t-tail"], p=[0.7, 0.3])),
        "light": "conventional",
        "fighter": str(rng.choice(["conventional", "twin"])),
        "glider": str(rng.choice(["conventional", "t-tail"], p=[0.3, 0.7])),
    }[style]
    return AirplaneParams(
        style=style,
        length=_f(rng.uniform(30.0, 45.0)),
        radius=_f(rad),
        span=_f(span),
        chord=_f(chord),
        taper=_f(taper),
        sweep=_f(sweep),
        dihedral=_f(rng.uniform(-3.0, 0.0) if style == "fighter" else rng.uniform(1.0, 6.0)),
        wing_pos=wing_pos,
        tail=tail,
        stabiliser=bool(style != "fighter" or rng.random() < 0.6),
        engines=int(rng.choice([2, 4], p=[0.7, 0.3])) if style == "airliner" else 0,
        blades=int(rng.choice([2, 3])) if style == "light" else 0,
        struts=bool(style == "light" and wing_pos == "high" and rng.random() < 0.7),
    )


def _radius(p: AirplaneParams, s: np.ndarray) -> np.ndarray:
    """Fuselage radius at distance ``s`` from the tail end (cm)."""
    L, R = p.length, p.radius * p.length
    lt, ln = _tail_len(p), {"fighter": 0.3, "light": 0.15}.get(p.style, 0.12) * L
    r_end = 0.55 if p.style == "fighter" else 0.12
    u = np.clip(s / lt, 0.0, 1.0)
    r = R * (r_end + (1.0 - r_end) * np.sin(0.5 * np.pi * u) ** 1.2)
    v = np.clip((s - (L - ln)) / ln, 0.0, 1.0)
    nose = {"fighter": (1 - v) ** 0.85, "light": 1 - 0.55 * v**2}.get(p.style, np.sqrt(1 - v**2))
    return np.where(s > L - ln, R * nose, r)


def _tail_len(p: AirplaneParams) -> float:
    return {"fighter": 0.08, "glider": 0.45}.get(p.style, 0.28) * p.length


def _upsweep(p: AirplaneParams, z: np.ndarray) -> np.ndarray:
    """Height of the fuselage axis above y = 0 at ``z`` (the tail cone sweeps up)."""
    lift = {"airliner": 0.55, "light": 0.35, "glider": 0.25}.get(p.style, 0.0)
    u = np.clip(1.0 - z / _tail_len(p), 0.0, 1.0)
    return lift * p.radius * p.length * u**2


def _fuselage(p: AirplaneParams) -> trimesh.Trimesh:
    L, R = p.length, p.radius * p.length
    s = np.linspace(0.0, L, 72)
    r = _radius(p, s)
    r[r < 1e-6 * R] = 0.0  # the nose tip lies on the axis
    prof = [np.array([[0.0, 0.0]]), np.column_stack([r, s])]
    if p.style == "light":  # cowling face and spinner
        sp = np.linspace(0.0, 1.0, 9)[:-1]
        prof.append(np.column_stack([0.38 * R * np.sqrt(1 - sp**2), L + 0.7 * R * sp]))
    prof.append(np.array([[0.0, L + (0.7 * R if p.style == "light" else 0.0)]]))
    mesh = revolve_y(np.vstack(prof), 64, phase=0.5)
    mesh.apply_transform(Y_TO_Z)
    v = mesh.vertices.copy()
    v[:, 1] += _upsweep(p, v[:, 2])
    mesh.vertices = v
    return mesh


def _surface(
    half_span: float,
    chord: float,
    taper: float,
    sweep: float,
    dihedral: float,
    root: tuple[float, float, float],
    thickness: float,
    vertical: bool = False,
    cant: float = 0.0,
) -> trimesh.Trimesh:
    """Lofted lifting surface; root = (x, y, z of the root leading edge).

    A wing (``vertical`` False) spans x from -half_span to +half_span; a fin rises from the
    root along +y by ``half_span``, leaning out along x by ``cant`` degrees.
    """
    af = airfoil_ring(thickness)
    x0, y0, z0 = root
    rings = []
    spans = [0.0, 1.0] if vertical else [-1.0, 0.0, 1.0]
    for f in spans:
        d = abs(f) * half_span
        c = chord * (1.0 - (1.0 - taper) * abs(f))
        z_le = z0 - d * np.tan(np.radians(sweep))
        if vertical:
            x = x0 + d * np.tan(np.radians(cant)) + c * af[:, 1]
            rings.append(np.column_stack([x, np.full(len(af), y0 + d), z_le - c * af[:, 0]]))
        else:
            y = y0 + d * np.tan(np.radians(dihedral)) + c * af[:, 1]
            rings.append(
                np.column_stack([np.full(len(af), x0 + f * half_span), y, z_le - c * af[:, 0]])
            )
    return loft(np.asarray(rings))


def _nacelle(rn: float, ln: float) -> trimesh.Trimesh:
    """Engine nacelle along +z (intake at z = ln, exhaust plug behind z = 0)."""
    prof = np.array(
        [
            [0.0, -0.12 * ln],
            [0.35 * rn, 0.0],
            [0.75 * rn, 0.0],
            [0.9 * rn, 0.25 * ln],
            [rn, 0.6 * ln],
            [0.97 * rn, ln],
            [0.88 * rn, ln],
            [0.84 * rn, 0.9 * ln],
            [0.25 * rn, 0.9 * ln],
            [0.0, 0.98 * ln],
        ]
    )
    mesh = revolve_y(prof, 40, phase=0.5)
    return mesh.apply_transform(Y_TO_Z)


def _engines(p: AirplaneParams, b: float, cr: float, z_wing: float, y_wing: float,
             t_wing: float) -> list[trimesh.Trimesh]:
    """Nacelles and pylons under the wing (half span b, root chord cr, root at y/z_wing)."""
    L, R = p.length, p.radius * p.length
    parts = []
    rn, ln = 0.42 * R, 0.16 * L
    for frac in (0.34,) if p.engines == 2 else (0.3, 0.6):
        for side in (-1.0, 1.0):
            d = frac * b
            c = cr * (1.0 - (1.0 - p.taper) * frac)
            z_le = z_wing - d * np.tan(np.radians(p.sweep))
            y_w = y_wing + d * np.tan(np.radians(p.dihedral))
            yc = y_w - 0.5 * t_wing * c - 1.15 * rn
            nac = _nacelle(rn, ln).apply_translation([side * d, yc, z_le - 0.45 * ln])
            z0, z1 = z_le - 0.4 * c, z_le + 0.3 * ln
            pylon = box(
                (0.22 * rn, y_w - yc, z1 - z0), [side * d, 0.5 * (yc + y_w), 0.5 * (z0 + z1)]
            )
            parts += [nac, pylon]
    return parts


def _propeller(p: AirplaneParams) -> list[trimesh.Trimesh]:
    """The nose propeller's blades (one bar for two blades)."""
    L, R = p.length, p.radius * p.length
    parts = []
    rp = 1.9 * R
    for k in range(p.blades):
        blade = box(
            (0.2 * R, 2 * rp if p.blades == 2 else rp, 0.06 * R),
            [0.0, 0.0 if p.blades == 2 else rp / 2, 0.0],
        )
        rot = tf.rotation_matrix(2 * np.pi * k / p.blades + 0.3, [0.0, 0.0, 1.0])
        pitch = tf.rotation_matrix(np.radians(20.0), [0.0, 1.0, 0.0])
        blade.apply_transform(tf.translation_matrix([0.0, 0.0, L + 0.22 * R]) @ rot @ pitch)
        parts.append(blade)
        if p.blades == 2:
            break
    return parts


def build_airplane(p: AirplaneParams) -> trimesh.Trimesh:
    """Airplane solid: nose at +z, wings along x, fin up along +y (cm)."""
    L, R = p.length, p.radius * p.length
    parts = [_fuselage(p)]
    b = 0.5 * p.span * L
    cr = p.chord * L
    z_wing = {"airliner": 0.6, "light": 0.7, "fighter": 0.72, "glider": 0.68}[p.style] * L
    y_wing = {"low": -0.55, "mid": 0.0, "high": 0.72}[p.wing_pos] * R + _upsweep(p, z_wing)
    t_wing = 0.06 if p.style == "fighter" else 0.13
    wing = dict(chord=cr, taper=p.taper, sweep=p.sweep, dihedral=p.dihedral)
    parts.append(_surface(b, root=(0.0, y_wing, z_wing), thickness=t_wing, **wing))

    lt = _tail_len(p)
    cf = {"fighter": 0.25, "glider": 0.13}.get(p.style, 0.16) * L
    hf = {"fighter": 0.16, "glider": 0.14, "light": 0.15}.get(p.style, 0.17) * L
    sweep_f = {"light": 25.0, "glider": 15.0}.get(p.style, 40.0)
    z_fin = min(cf + 0.03 * L, lt + 0.5 * cf) if p.style != "fighter" else cf + 0.01 * L
    fin = dict(chord=cf, taper=0.75 if p.tail == "t-tail" else 0.45, sweep=sweep_f, dihedral=0.0)
    fin_y = float(_upsweep(p, np.array(z_fin - 0.5 * cf)))
    if p.tail == "twin":
        for side in (-1.0, 1.0):
            root = (side * 0.55 * R, fin_y, z_fin)
            parts.append(
                _surface(0.8 * hf, root=root, thickness=0.07, vertical=True, cant=side * 18, **fin)
            )
    else:
        parts.append(_surface(hf, root=(0.0, fin_y, z_fin), thickness=0.1, vertical=True, **fin))
    if p.stabiliser:
        bs = {"glider": 0.22, "fighter": 0.3}.get(p.style, 0.36) * L * 0.5
        cs = {"glider": 0.07, "fighter": 0.16}.get(p.style, 0.11) * L
        stab = dict(chord=cs, taper=0.45, sweep=0.8 * p.sweep + 5.0, dihedral=p.dihedral)
        if p.tail == "t-tail":
            z_tip = z_fin - hf * np.tan(np.radians(sweep_f))
            root = (0.0, fin_y + 0.95 * hf, z_tip + 0.1 * cs)
        else:
            root = (0.0, float(_upsweep(p, np.array(0.5 * cs))), 1.02 * cs + 0.02 * L)
        parts.append(_surface(bs, root=root, thickness=0.09, **stab))

    if p.engines:
        parts += _engines(p, b, cr, z_wing, y_wing, t_wing)
    if p.blades:
        parts += _propeller(p)
    if p.struts:
        for side in (-1.0, 1.0):
            d = 0.45 * b
            z_s = z_wing - 0.35 * cr
            a = np.array([side * 0.7 * R, -0.35 * R, z_s])
            top = np.array([side * d, y_wing + d * np.tan(np.radians(p.dihedral)), z_s])
            parts.append(
                creation.cylinder(radius=0.08 * R, segment=np.array([a, top]), sections=12)
            )
    if p.style != "airliner":
        z_c, rz, ry = {
            "light": (L - 0.28 * L, 0.12 * L, 0.75),
            "fighter": (L - 0.26 * L, 0.11 * L, 0.7),
            "glider": (L - 0.2 * L, 0.11 * L, 0.75),
        }[p.style]
        canopy = creation.icosphere(3, radius=1.0)
        canopy.apply_scale([0.7 * R, ry * R, rz])
        parts.append(canopy.apply_translation([0.0, 0.55 * R, z_c]))
    return union(parts)


def describe_airplane(p: AirplaneParams) -> str:
    """Short caption of an airplane."""
    tail = {"conventional": "a conventional tail", "t-tail": "a T-tail", "twin": "twin tail fins"}
    if p.style == "airliner":
        kind = "four-engine long-range" if p.engines == 4 else "twin-engine"
        n = "four" if p.engines == 4 else "two"
        return (
            f"a {kind} passenger jet airplane with swept low wings, {n} engines under the "
            f"wings and {tail[p.tail]}"
        )
    if p.style == "light":
        struts = " braced by struts" if p.struts else ""
        n = "two" if p.blades == 2 else "three"
        return (
            f"a small propeller airplane with straight {p.wing_pos} wings{struts}, a {n}-blade "
            "propeller and a raised cockpit"
        )
    if p.style == "fighter":
        wings = "delta" if not p.stabiliser else "swept"
        fins = "twin tail fins" if p.tail == "twin" else "a single tail fin"
        return f"a fighter jet airplane with {wings} wings, a bubble canopy and {fins}"
    return (
        f"a glider airplane with very long slender {p.wing_pos}-mounted wings, a slim fuselage "
        f"and {tail[p.tail]}"
    )
