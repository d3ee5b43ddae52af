"""The nearness channel of a prior that sees depth: its encoding, the training renders against
stage 1's, and a 3-channel prior widened to four."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
import torch
import trimesh
from analytic_touches import TrueSphere
from tiny_prior import TINY, VOCAB, tiny_model

from reconstruct.guidance.prior import PriorGuidance, PriorModel
from reconstruct.guidance.prior.data import render_normal_views, stage1_like_bound
from reconstruct.guidance.prior.train import warm_start
from reconstruct.render import (
    NeuSConfig,
    encode_nearness,
    object_fov,
    orbit_cameras,
    render_normal_maps,
    render_pinhole,
)
from reconstruct.stage1.guided_views import guidance_images
from tactbench.errors import TactbenchError

WIDE = dataclasses.replace(TINY, unet=dataclasses.replace(TINY.unet, image_channels=4))


def test_nearness_is_one_at_the_bound_front_half_at_its_centre_and_zero_behind():
    cams = torch.eye(4).repeat(2, 1, 1)
    cams[:, :3, 3] = torch.tensor([[1.0, 0.0, 3.0], [1.0, 2.0, 0.0]])  # 3 and 2 from the centre
    t = torch.tensor([[[2.0, 3.0, 4.0]], [[1.0, 2.0, 3.0]]])
    q = encode_nearness(t, torch.ones_like(t), cams, [1.0, 0.0, 0.0], 1.0)
    assert q.shape == (2, 1, 1, 3)
    np.testing.assert_allclose(q[:, 0, 0].numpy(), [[1.0, 0.5, 0.0]] * 2, atol=1e-6)
    half = encode_nearness(t * 0.5, torch.full_like(t, 0.5), cams, [1.0, 0.0, 0.0], 1.0)
    np.testing.assert_allclose(half.numpy(), 0.5 * q.numpy(), atol=1e-6)
    frozen = np.array([1.0, 0.0, 0.0])
    frozen.setflags(write=False)  # as a SceneBound's centre: no warning, the same values
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        torch.testing.assert_close(encode_nearness(t, torch.ones_like(t), cams, frozen, 1.0), q)


def test_training_nearness_matches_stage1_guidance_on_a_sphere():
    """The fourth channel of the prior's training renders and of stage 1's guided views agree
    (same cameras and bound); at the centre it is (R_b + 0.3) / 2 R_b."""
    mesh = trimesh.creation.icosphere(subdivisions=5, radius=0.3)
    bound = stage1_like_bound(mesh, np.random.default_rng(0))
    cams, k = orbit_cameras(bound, 3, torch.Generator().manual_seed(0), size=32,
                            fov_deg=object_fov(1.5))
    ours = render_normal_views(mesh, cams.numpy(), k.numpy(), 32, 2, [bound] * 3)[..., 3]
    out = render_pinhole(TrueSphere(0.3), cams, k, 32, 32, 2000.0, NeuSConfig(), bound)
    theirs = render_normal_maps(TrueSphere(0.3), cams, k, 32, 2000.0, NeuSConfig(), bound,
                                nearness=True)[:, 3].numpy()
    expect = (bound.radius + 0.3) / (2 * bound.radius)
    np.testing.assert_allclose(ours[:, 15:17, 15:17], expect, atol=0.01)
    assert np.all(ours[:, 0, 0] == 0.0)  # background
    solid = out["opacity"].numpy() > 0.99
    assert np.mean(np.abs(ours - theirs)[solid]) < 0.005  # measured: 0.0022
    assert np.mean(np.abs(ours - theirs)) < 0.02  # with the edges (ray-cast vs NeuS): 0.011


def test_guided_views_carry_nearness_for_a_four_channel_prior():
    from reconstruct.geometry import SceneBound
    from reconstruct.guidance import ViewConfig
    from reconstruct.render import get_profile

    bound = SceneBound(np.zeros(3), 0.45)
    img = guidance_images(TrueSphere(0.3), bound, torch.tensor(2000.0), get_profile("cpu-fast"),
                          ViewConfig(count=2, size=32), 1.5, torch.Generator().manual_seed(0),
                          nearness=True)
    assert img.shape == (2, 4, 32, 32)
    np.testing.assert_allclose(img[:, 3, 15:17, 15:17].numpy(), 0.75 / 0.9, atol=0.01)
    assert PriorGuidance(model=PriorModel(WIDE, VOCAB)).nearness
    assert not PriorGuidance(model=tiny_model(0)).nearness


def test_widened_warm_start_keeps_the_normal_channels_and_ignores_nearness_at_first():
    old = tiny_model(0)
    new = PriorModel(WIDE, VOCAB)
    warm_start(new, old)
    g = torch.Generator().manual_seed(1)
    x = torch.randn((2, 4, 16, 16), generator=g)
    t, cond = torch.tensor([10, 60]), old.embed(["a mug", ""])
    with torch.no_grad():
        eps_old = old(x[:, :3], t, cond)
        eps_new = new(x, t, cond)
        x[:, 3] = 5.0
        eps_moved = new(x, t, cond)
    torch.testing.assert_close(eps_new[:, :3], eps_old)
    torch.testing.assert_close(eps_moved, eps_new)
    with pytest.raises(TactbenchError, match="architecture"):
        warm_start(tiny_model(0), new)  # four channels into three


def test_stage2_mesh_views_carry_the_same_nearness():
    """Stage 2's rasterised views of a sphere mesh: the fourth channel is stage 1's nearness
    at the centre and 0 on the background."""
    from reconstruct.geometry import SceneBound
    from reconstruct.stage2.guided_views import mesh_normal_maps

    mesh = trimesh.creation.icosphere(subdivisions=4, radius=0.3)
    verts = torch.as_tensor(mesh.vertices, dtype=torch.float64)
    faces = torch.as_tensor(mesh.faces, dtype=torch.int64)
    bound = SceneBound(np.zeros(3), 0.45)
    img = mesh_normal_maps(verts, faces, bound, 1.5, 2, 32, torch.Generator().manual_seed(0),
                           nearness=True)
    assert img.shape == (2, 4, 32, 32)
    np.testing.assert_allclose(img[:, 3, 15:17, 15:17].numpy(), 0.75 / 0.9, atol=0.01)
    assert float(img[:, 3, 0, 0].abs().max()) == 0.0
