"""Stage-1 losses: zero for the true SDF of a sphere observed by exact touches, not otherwise."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from analytic_touches import SENSOR, TrueSphere, sphere_touches

from reconstruct import losses
from reconstruct.geometry import bound_from_points
from reconstruct.observations import TactileObservations
from reconstruct.stage1 import LossWeights, SamplerConfig, Stage1Config
from reconstruct.stage1.sampler import TactileData
from reconstruct.stage1.tactile_loss import tactile_losses

R = 0.05
CENTRE = (0.01, -0.02, 0.03)


@pytest.fixture(scope="module")
def obs() -> TactileObservations:
    return TactileObservations.from_touches(sphere_touches(R, CENTRE, k=12), SENSOR.to_dict())


def _terms(obs, sphere, seed=0, kind="l1", **cfg):
    config = Stage1Config(sampler=SamplerConfig(rays=4096, normal_rays=1024, free_points=4096,
                                                **cfg), losses=LossWeights(kind=kind))
    data = TactileData.from_observations(obs, config.sampler)
    g = torch.Generator().manual_seed(seed)
    batch = data.sample(config.sampler, g)
    bound = bound_from_points(obs.points)
    eik = bound.from_unit(torch.rand(512, 3, generator=g) * 2 - 1).float()
    variance = torch.tensor(1.2)  # s = exp(12) / radius: a sharp NeuS surface
    return tactile_losses(sphere, batch, eik, config, bound.radius, variance, g), batch


def test_the_touches_are_exact(obs):
    assert obs.mask.sum() > 1000
    dist = np.linalg.norm(obs.points - np.array(CENTRE), axis=1)
    assert np.abs(dist - R).max() < 1e-7
    cos = np.einsum("ij,ij->i", obs.point_normals, obs.points - CENTRE) / R
    assert np.abs(cos - 1).max() < 1e-6


@pytest.mark.parametrize("kind", ["l1", "l2"])
def test_losses_vanish_for_the_true_sdf(obs, kind):
    terms, batch = _terms(obs, TrueSphere(R, CENTRE), kind=kind)
    for name in ("sdf", "band", "free", "normal", "eikonal"):
        assert float(terms[name]) < 1e-6, (name, float(terms[name]))
    # the samples do probe the bands and the sensors' volume
    assert float(batch.offset.min()) < -0.9e-3 and float(batch.offset.max()) > 2.9e-3
    free_sdf = TrueSphere(R, CENTRE).sdf(batch.free_points)
    assert float(free_sdf.min()) >= 0 and float(free_sdf.max()) > 5e-3


def test_rendered_depth_matches_for_the_true_sdf(obs):
    terms, _ = _terms(obs, TrueSphere(R, CENTRE), render_rays=256)
    assert float(terms["depth"]) < 2e-4  # bound radii (~15 um): NeuS bias of a sharp surface
    assert float(terms["normal"]) < 1e-3


@pytest.mark.parametrize("dr", [1e-3, -1e-3])
def test_losses_see_a_wrong_radius(obs, dr):
    terms, _ = _terms(obs, TrueSphere(R + dr, CENTRE))
    radius = bound_from_points(obs.points).radius
    assert float(terms["sdf"]) == pytest.approx(abs(dr) / radius, rel=0.05)  # |sdf| = |dr|
    assert float(terms["band"]) > 0.05 * abs(dr) / radius
    assert float(terms["eikonal"]) < 1e-6 and float(terms["normal"]) < 1e-6  # still a sphere


def test_free_space_sees_a_sphere_filling_the_sensors(obs):
    # (free-space samples stop band_out = 3 mm before the touched surface)
    assert float(_terms(obs, TrueSphere(R + 5e-3, CENTRE))[0]["free"]) > 1e-4


def test_ray_band_loss_is_the_distance_bound():
    offset = torch.tensor([2.0, 2.0, 2.0, -1.0, -1.0, 0.0])
    sdf = torch.tensor([1.0, 3.0, -0.5, -0.5, 0.5, 0.0])
    # in bounds, too far (3 > 2), wrong side in front, in bounds behind, wrong side behind
    expect = (0 + 1 + 0.5 + 0 + 0.5 + 0) / 6
    assert float(losses.ray_band_loss(sdf, offset)) == pytest.approx(expect)
    assert float(losses.ray_band_loss(sdf, offset, "l2")) == pytest.approx((1 + 0.25 + 0.25) / 6)


def test_small_losses_by_hand():
    assert float(losses.free_space_loss(torch.tensor([0.5, -0.25, 2.0]), 0.0)) == pytest.approx(
        0.25 / 3)
    assert float(losses.free_space_loss(torch.tensor([0.5]), 1.0)) == pytest.approx(0.5)
    g = torch.tensor([[3.0, 0, 0], [0, 0.5, 0]])
    assert float(losses.eikonal_loss(g)) == pytest.approx((4 + 0.25) / 2)
    n = torch.tensor([[0.0, 0, 1]])
    assert float(losses.normal_l1_loss(torch.tensor([[0.0, 0, 5]]), n)) == pytest.approx(0)
    assert float(losses.normal_l1_loss(torch.tensor([[1.0, 0, 0]]), n)) == pytest.approx(2)
    tilt = torch.tensor([[math.sin(0.3), 0, math.cos(0.3)]])
    assert float(losses.normal_cosine_loss(tilt, n)) == pytest.approx(1 - math.cos(0.3))
    pred, target = torch.tensor([1.0, 2.0]), torch.tensor([1.5, 2.0])
    assert float(losses.depth_l1_loss(pred, target)) == pytest.approx(0.25)
    assert float(losses.depth_l1_loss(pred, target, torch.tensor([1.0, 3.0]))) == pytest.approx(
        0.125)
    assert float(losses.sdf_target_loss(torch.zeros(0), torch.zeros(0))) == 0.0  # empty: 0


def test_linear_ramp():
    assert losses.linear_ramp(0, 0, 6000, 0.1, 4.0) == pytest.approx(0.1)
    assert losses.linear_ramp(3000, 0, 6000, 0.1, 4.0) == pytest.approx(2.05)
    assert losses.linear_ramp(9000, 0, 6000, 0.1, 4.0) == pytest.approx(4.0)
    assert losses.linear_ramp(5, 10, 10, 1.0, 2.0) == 1.0
    assert losses.linear_ramp(10, 10, 10, 1.0, 2.0) == 2.0
