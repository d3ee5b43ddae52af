"""Normalisation (ShapeNet ``model_normalized`` convention) and validation of meshes."""

from __future__ import annotations

import numpy as np
import trimesh

from tactbench.errors import TactbenchError
from tactbench.vec import norm, quantize

VERTEX_STEP = 2.0**-26  # normalised units
# Proper rotations (exact: signed permutations) taking the named axis of a mesh to +y.
UP_ROTATIONS: dict[str, np.ndarray] = {
    "y": np.eye(3),
    "-y": np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]]),
    "z": np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),
    "-z": np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),
    "x": np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]),
    "-x": np.array([[0.0, 1, 0], [-1, 0, 0], [0, 0, 1]]),
}


def turn_up(mesh: trimesh.Trimesh, up: str) -> trimesh.Trimesh:
    """A copy of ``mesh`` turned so that its axis ``up`` ("z", "-x", ...) points along +y."""
    rot = UP_ROTATIONS[up]
    return trimesh.Trimesh(np.asarray(mesh.vertices, np.float64) @ rot.T,
                           np.asarray(mesh.faces).copy(), process=False)


def normalize_mesh(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, np.ndarray, float]:
    """Centre a mesh at its bounding-box centre and scale its bounding-box diagonal to 1.

    Returns ``(normalised copy, centre (3,) in input units, diagonal in input units)`` so that
    ``normalised.vertices == (mesh.vertices - centre) / diag`` rounded to ``VERTEX_STEP``
    (2^-26, 3 nm at a 20 cm diagonal): the procedural shapes use transcendental functions whose
    last bits differ between CPUs, and the rounding makes the mesh, and all that is simulated
    on it, the same on every machine. The input is not modified.
    """
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    if len(vertices) == 0:
        raise TactbenchError("cannot normalise an empty mesh; give a mesh with vertices and faces")
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    centre = 0.5 * (lo + hi)
    diag = float(norm(hi - lo))
    if not np.isfinite(diag) or diag <= 0.0:
        raise TactbenchError("cannot normalise a mesh whose bounding box has zero size")
    out = trimesh.Trimesh(
        vertices=quantize((vertices - centre) / diag, VERTEX_STEP),
        faces=np.asarray(mesh.faces).copy(), process=False,
    )
    return out, centre, diag


MAX_EXTENT = 1e9  # mesh units across; trimesh merges vertices on a 1e-8 grid in int64


def validate_mesh(mesh: trimesh.Trimesh, source: str) -> list[str]:
    """Repair light problems of ``mesh`` in place and check that it is usable.

    Repairs: merge duplicate vertices, drop degenerate and duplicate faces and unused
    vertices, make the winding consistent and outward. ``source`` names the mesh in messages.
    Returns warnings (e.g. not watertight, several parts). Raises ``TactbenchError`` for an
    empty mesh, non-finite vertices or zero surface area.
    """
    name = f"mesh '{source}'"
    if len(mesh.vertices) == 0 or len(mesh.faces) == 0:
        what = "no vertices" if len(mesh.vertices) == 0 else "no faces"
        raise TactbenchError(
            f"{name} has {what}; export it as a triangle mesh or pick another file"
        )
    if not np.all(np.isfinite(mesh.vertices)):
        raise TactbenchError(
            f"{name} has non-finite (NaN or inf) vertex coordinates; fix the export or pick "
            "another file"
        )
    extent = float(np.linalg.norm(np.ptp(mesh.vertices, axis=0)))
    if extent > MAX_EXTENT:  # vertex merging would overflow and call it degenerate
        raise TactbenchError(
            f"{name} is {extent:.3g} units across, beyond any length unit; rescale it (meshes "
            "in m, mm or um are all fine: each is normalised to a diagonal of 1)"
        )
    if not mesh.area > 0.0:
        raise TactbenchError(
            f"{name} has zero surface area (all faces degenerate); pick a mesh with real faces"
        )

    warnings: list[str] = []
    n_faces = len(mesh.faces)
    mesh.merge_vertices(merge_tex=True, merge_norm=True)  # by position only (UV seams too)
    mesh.update_faces(mesh.nondegenerate_faces(height=1e-12 * float(mesh.scale)))
    mesh.update_faces(mesh.unique_faces())
    mesh.remove_unreferenced_vertices()
    if len(mesh.faces) == 0 or not mesh.area > 0.0:
        raise TactbenchError(
            f"{name} has zero surface area (all faces degenerate); pick a mesh with real faces"
        )
    if len(mesh.faces) < n_faces:
        warnings.append(f"{name}: removed {n_faces - len(mesh.faces)} degenerate/duplicate faces")
    trimesh.repair.fix_normals(mesh)
    if not mesh.is_watertight:
        warnings.append(
            f"{name} is not watertight (open boundary edges); inside/outside and volume are "
            "only approximate"
        )
    n_parts = int(mesh.body_count)
    if n_parts > 1:
        warnings.append(f"{name} has {n_parts} disconnected parts")
    return warnings
