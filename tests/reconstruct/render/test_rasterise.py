"""The CPU rasteriser: hits, depths and normals of analytic meshes against Open3D ray casting
and exact geometry, and gradients that move with the surface."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import torch
import trimesh

from reconstruct.render import closest_points, rasterise
from reconstruct.render.rasterise import ray_triangle


def _rays(n: int, spread: float = 0.3, seed: int = 0):
    g = np.random.default_rng(seed)
    d = np.c_[g.uniform(-spread, spread, (n, 2)), -np.ones(n)]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return torch.tensor(np.tile([0.0, 0.0, 2.0], (n, 1))), torch.tensor(d)


def test_sphere_depth_and_normals_match_ray_casting():
    mesh = trimesh.creation.icosphere(4, radius=0.5)
    verts, faces = torch.tensor(mesh.vertices), torch.tensor(mesh.faces)
    o, d = _rays(2000)
    hits = rasterise(verts, faces, o, d)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(mesh.vertices.astype(np.float32)),
                        o3d.core.Tensor(mesh.faces.astype(np.uint32)))
    ref = scene.cast_rays(o3d.core.Tensor(torch.cat((o, d), 1).numpy().astype(np.float32)))
    t_ref = ref["t_hit"].numpy()
    h = hits.hit.numpy()
    assert np.array_equal(h, np.isfinite(t_ref)) and h.mean() > 0.3
    assert np.abs(hits.t.numpy()[h] - t_ref[h]).max() < 1e-5
    assert np.all(hits.t.numpy()[~h] == 0)
    p = (o + hits.t[:, None] * d)[hits.hit]
    exact = p / p.norm(dim=1, keepdim=True)  # the sphere's own normal
    assert float((hits.normal[hits.hit] - exact).norm(dim=1).max()) < 0.01


def test_plane_depth_is_exact_and_moves_with_the_vertices():
    verts = torch.tensor([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], dtype=torch.float64,
                         requires_grad=True)
    faces = torch.tensor([[0, 1, 2], [0, 2, 3]])
    o, d = _rays(200)
    hits = rasterise(verts, faces, o, d)
    assert bool(hits.hit.all())
    np.testing.assert_allclose(hits.t.detach().numpy(), 2.0 / -d[:, 2].numpy(), rtol=1e-12)
    np.testing.assert_allclose(hits.normal.detach().numpy(), np.tile([0, 0, 1.0], (200, 1)))
    hits.t[0].backward()  # lifting the plane by dz shortens the ray by dz / |d_z|
    dz = float(verts.grad[:, 2].sum())
    assert abs(dz - 1.0 / float(d[0, 2])) < 1e-9


def test_ray_triangle_barycentrics():
    tri = torch.tensor([[[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]], dtype=torch.float64)
    t, u, v = ray_triangle(torch.tensor([[0.2, 0.3, 1.0]], dtype=torch.float64),
                           torch.tensor([[0.0, 0, -1]], dtype=torch.float64), tri)
    assert (float(t), float(u), float(v)) == (1.0, 0.2, 0.3)


def test_closest_points_lie_on_the_sphere():
    mesh = trimesh.creation.icosphere(4, radius=0.5)
    verts, faces = torch.tensor(mesh.vertices), torch.tensor(mesh.faces)
    q = torch.randn(300, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(1))
    near = closest_points(verts, faces, q)
    assert float((near.norm(dim=1) - 0.5).abs().max()) < 2e-3
    direction = torch.nn.functional.normalize(q, dim=1)
    assert float((near / near.norm(dim=1, keepdim=True) - direction).norm(dim=1).max()) < 0.05
