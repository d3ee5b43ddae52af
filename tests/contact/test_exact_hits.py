"""tactbench.contact.exact_hits: float64 hits that do not depend on which face Embree reports."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import trimesh

from tactbench.contact.exact_hits import face_frames, refine_hits, vertex_faces
from tactbench.contact.raycast import Scene


def down_rays(xy: np.ndarray, z: float = 0.3) -> np.ndarray:
    rays = np.zeros((len(xy), 6), np.float32)
    rays[:, :2], rays[:, 2], rays[:, 5] = xy, z, -1.0
    return rays


def test_hits_agree_with_embree_and_are_float64_exact():
    mesh = trimesh.creation.icosphere(4, radius=0.05)
    scene = Scene(mesh)
    xy = np.random.default_rng(0).uniform(-0.06, 0.06, (20000, 2))
    rays = down_rays(xy)
    hits = scene.cast_rays(rays)
    raw = scene._scene.cast_rays(o3d.core.Tensor.from_numpy(rays))
    embree_t = raw["t_hit"].numpy().astype(np.float64)
    hit = np.isfinite(embree_t)
    assert np.array_equal(np.isfinite(hits.t), hit) and hit.sum() > 5000
    assert np.abs(hits.t[hit] - embree_t[hit]).max() < 1e-6  # float32 vs float64
    # the hit lies on the reported face's plane to float64 precision
    frames = face_frames(mesh.vertices, mesh.faces)
    p = rays[hit, :3].astype(np.float64) + hits.t[hit, None] * rays[hit, 3:].astype(np.float64)
    f = hits.face[hit]
    off = np.einsum("ij,ij->i", p - frames[0][f], frames[3][f])
    assert np.abs(off).max() < 1e-15
    assert np.allclose(np.abs(hits.normal[hit]), np.abs(frames[3][f]).astype(np.float32))


def test_a_ray_through_a_shared_edge_gets_one_answer_whichever_face_embree_picked():
    mesh = trimesh.creation.icosphere(3, radius=0.05)
    middle = mesh.vertices[mesh.face_adjacency_edges].mean(1)  # (E, 3) edge midpoints
    top = middle[:, 2] > 0.02  # edges seen from above, away from the silhouette
    upper, rays = mesh.face_adjacency[top][:200], down_rays(middle[top][:200, :2])
    v0, e1, e2, _ = face_frames(mesh.vertices, mesh.faces)
    ring = vertex_faces(mesh.faces, len(mesh.vertices))
    faces = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    out = []
    for side in (0, 1):  # pretend Embree reported one neighbour, then the other
        t, face = np.empty(len(rays)), np.empty(len(rays), np.int64)
        refine_hits(upper[:, side].astype(np.uint32), rays, faces, v0, e1, e2, *ring, t, face)
        out.append((t, face))
    assert np.array_equal(out[0][0], out[1][0]) and np.array_equal(out[0][1], out[1][1])
    assert np.isfinite(out[0][0]).all()
    assert np.isin(out[0][1], upper).all()  # one of the two faces of the edge


def test_vertex_faces_lists_every_face_around_a_vertex():
    mesh = trimesh.creation.icosphere(2)
    start, ring = vertex_faces(mesh.faces, len(mesh.vertices))
    for vert in (0, 7, 41):
        got = set(ring[start[vert]:start[vert + 1]].tolist())
        assert got == set(np.nonzero((mesh.faces == vert).any(axis=1))[0].tolist())
