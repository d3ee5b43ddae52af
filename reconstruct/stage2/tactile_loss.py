"""The stage-2 terms of one step on the current marching-tets mesh (unweighted; lengths in
bound radii): rasterised depth and normals against the touches' contact pixels, the contact
points' distance to the mesh, free space on pixels without contact, normal consistency."""

from __future__ import annotations

from torch import Tensor

from reconstruct.geometry import face_adjacency, face_normals
from reconstruct.losses import (
    depth_l1_loss,
    free_space_loss,
    normal_consistency_loss,
    normal_l1_loss,
)
from reconstruct.render import (
    closest_points,
    mesh_scene,
    rasterise,
    vertex_normals,
)
from reconstruct.stage2.touch_rays import RayBatch


def stage2_terms(verts: Tensor, faces: Tensor, contact: RayBatch, free: RayBatch,
                 radius: float) -> tuple[dict[str, Tensor], dict[str, float]]:
    """The terms (depth, normal, surface, free, consistency) and what to log (hit fractions)
    of the mesh ``verts`` (V, 3) metres / ``faces`` (F, 3) against the sampled rays."""
    scene = mesh_scene(verts, faces)
    vn = vertex_normals(verts, faces)
    hits = rasterise(verts, faces, contact.origins, contact.directions, vn, scene)
    h = hits.hit
    near = closest_points(verts, faces, contact.point, scene)
    gap = None
    terms = {
        "depth": depth_l1_loss(hits.t[h], contact.t_obs[h]) / radius,
        "normal": normal_l1_loss(hits.normal[h], contact.normal[h], normalize=False),
        "surface": (near - contact.point).norm(dim=1).mean() / radius,
        "consistency": normal_consistency_loss(face_normals(verts, faces), face_adjacency(faces)),
    }
    if len(free.origins):
        free_hits = rasterise(verts, faces, free.origins, free.directions, vn, scene)
        f = free_hits.hit
        gap = free_hits.t[f] - free.t_free[f]
        terms["free"] = free_space_loss(gap / radius)
    log = {"hit": float(h.double().mean()) if len(h) else 0.0,
           "free_violations": 0.0 if gap is None else float((gap < 0).double().mean())}
    return terms, log
