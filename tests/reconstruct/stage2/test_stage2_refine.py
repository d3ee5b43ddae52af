"""Stage 2 on exact touches of a sphere: the grid it starts from, one step that lowers the
tactile loss, a short refinement that brings a wrong radius to the touches, determinism."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from stage2_scene import CENTRE, R

from reconstruct.geometry import bound_from_points
from reconstruct.stage2 import DMTet, Stage2Config, Stage2Weights, refine
from reconstruct.stage2.optimise import make_optimiser, tactile_total, take_step
from reconstruct.stage2.tactile_loss import stage2_terms
from reconstruct.stage2.touch_rays import TouchRays
from tactbench.errors import TactbenchError
from tactbench.eval.metrics import touch_surface_error

CONFIG = Stage2Config(steps=30, resolution=24, contact_rays=1024, free_rays=512, views=0)


def sphere_sdf(radius: float):
    c = torch.as_tensor(CENTRE, dtype=torch.float32)
    return lambda x: (x - c).norm(dim=-1) - radius


def test_grid_starts_on_the_given_surface(obs):
    bound = bound_from_points(obs.points, 1.5)
    model = DMTet(sphere_sdf(R), bound, CONFIG)
    verts, faces = model.surface()
    dist = (verts.detach().numpy() - CENTRE)
    assert np.abs(np.linalg.norm(dist, axis=1) - R).max() < 0.02 * R
    assert torch.equal(model.positions(), model.rest)  # no offsets yet
    assert len(faces) > 100


def test_one_step_lowers_the_tactile_loss(obs):
    bound = bound_from_points(obs.points, 1.5)
    config = dataclasses.replace(CONFIG, weights=Stage2Weights(consistency=0.0))
    model = DMTet(sphere_sdf(1.06 * R), bound, config)
    opt = make_optimiser(model, config)
    batch = TouchRays.from_observations(obs, config.free_clearance, config.ray_start).sample(
        1024, 512, 32, torch.Generator().manual_seed(0))
    r = float(bound.radius)

    def loss() -> float:
        with torch.no_grad():
            verts, faces = model.surface()
            return float(tactile_total(stage2_terms(verts, faces, *batch, r)[0], config))

    before = loss()
    take_step(model, opt, batch, config, r)
    assert loss() < 0.99 * before


def test_refinement_brings_a_wrong_radius_to_the_touches(obs):
    bound = bound_from_points(obs.points, 1.5)
    mesh, record = refine(obs, sphere_sdf(1.03 * R), bound, CONFIG, seed=0)
    touched = np.linalg.norm(obs.points - CENTRE, axis=1)
    assert abs(np.median(touched) - R) < 1e-4
    dist, angle = touch_surface_error(mesh, obs.points, obs.point_normals)
    assert dist < 0.1 * 0.03 * R and angle < 3.0  # most of the 1.5 mm at the touches gone
    assert record["steps"] == 30 and record["history"][-1]["hit"] > 0.95
    again, _ = refine(obs, sphere_sdf(1.03 * R), bound, CONFIG, seed=0)
    assert np.array_equal(mesh.vertices, again.vertices)


def test_lost_surface_is_one_error(obs):
    bound = bound_from_points(obs.points, 1.5)
    model = DMTet(sphere_sdf(R), bound, CONFIG)
    with torch.no_grad():
        model.sdf.fill_(1.0)
    batch = TouchRays.from_observations(obs, 0.0, 1e-2).sample(8, 8, 4, torch.Generator())
    with pytest.raises(TactbenchError, match="lost the surface"):
        take_step(model, make_optimiser(model, CONFIG), batch, CONFIG, float(bound.radius))


@pytest.mark.parametrize("bad", [{"steps": -1}, {"resolution": 4}, {"deform": 0.5},
                                 {"band": 0.2}, {"view_size": 4}, {"keep_parts": 1.5},
                                 {"keep_parts": -0.1}])
def test_bad_settings(bad):
    with pytest.raises(TactbenchError, match="stage-2 settings"):
        Stage2Config(**bad)


def test_profiles():
    paper = Stage2Config.profile("paper")
    assert (paper.resolution, paper.level, paper.weights.depth, paper.weights.normal,
            paper.weights.consistency, paper.lr_sdf) == (256, -0.03, 25.0, 5.0, 100.0, 1e-2)
    with pytest.raises(TactbenchError, match="cpu-fast"):
        Stage2Config.profile("nope")


def test_the_anchor_holds_untouched_values_and_frees_the_touched(obs):
    bound = bound_from_points(obs.points, 1.5)
    anchored = dataclasses.replace(CONFIG, weights=Stage2Weights(anchor=1000.0))
    model = DMTet(sphere_sdf(1.03 * R), bound, anchored, obs.points)
    start, w = model.anchor
    assert float(model.anchor_loss().detach()) == 0.0 and 0 < float(w.mean()) < 1
    free = DMTet(sphere_sdf(1.03 * R), bound, CONFIG, obs.points)
    assert free.anchor is None  # weight 0: off
    rays = TouchRays.from_observations(obs, CONFIG.free_clearance, CONFIG.ray_start)
    drift = []
    for m, cfg in ((model, anchored), (free, CONFIG)):
        opt, g = make_optimiser(m, cfg), torch.Generator().manual_seed(0)
        for _ in range(15):
            take_step(m, opt, rays.sample(1024, 512, 32, g), cfg, float(bound.radius))
        drift.append(float((m.sdf.detach() - start)[w == 1].abs().mean()))
    assert drift[0] < 0.5 * drift[1]  # untouched values held near stage 1's
    mesh, _ = refine(obs, sphere_sdf(1.03 * R), bound, anchored, seed=0)
    dist, _ = touch_surface_error(mesh, obs.points, obs.point_normals)
    assert dist < 0.1 * 0.03 * R  # still free at the touches
