"""The stage-1 surface: marching cubes of the fitted field, or the hull when it has none."""

from __future__ import annotations

from typing import Any

import trimesh

from reconstruct.geometry import extract_mesh
from reconstruct.methods.base import add_note
from reconstruct.methods.hull import convex_hull
from reconstruct.observations import TactileObservations
from reconstruct.stage1.config import MeshingConfig
from reconstruct.stage1.optimise import Stage1Fit


def stage1_mesh(fit: Stage1Fit, obs: TactileObservations, meshing: MeshingConfig, seed: int,
                seconds: float) -> trimesh.Trimesh:
    """The largest connected zero-level surface of the fitted field (world metres), or with
    ``meshing.fallback = "hull"`` the contact points' convex hull when there is none. The last
    logged losses go to ``mesh.metadata["stage1"]``."""
    mesh = extract_mesh(fit.field.sdf, fit.bound, meshing.resolution, largest_only=True)
    last = last_values(fit.history)
    info: dict[str, Any] = {"bound": fit.bound.to_dict(), "seconds_fit": round(seconds, 2),
                            "last": {k: round(float(v), 6) for k, v in last.items()}}
    if len(mesh.faces) == 0:
        if meshing.fallback != "hull":
            raise ValueError("the fitted SDF has no zero level set inside the scene bound")
        pts, _ = obs.subsample(200_000, seed)
        mesh = add_note(convex_hull(pts), "stage 1 found no surface; fell back to the hull")
        info["fallback"] = "hull"
    mesh.metadata["stage1"] = info
    return mesh


def last_values(history: list[dict[str, Any]]) -> dict[str, float]:
    """The numbers of the last logged step."""
    if not history:
        return {}
    return {k: v for k, v in history[-1].items() if isinstance(v, int | float)}
