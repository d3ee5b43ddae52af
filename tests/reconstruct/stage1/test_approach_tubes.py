"""The free tubes of active touches' approaches in stage 1's sampler."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import torch
from sphere_scene import CENTRE, R

from reconstruct.stage1 import SamplerConfig
from reconstruct.stage1.sampler import TactileData, approach_tubes
from tactbench.dataset import APPROACH_CLEARANCE


def _with_paths(obs, length: float):
    """Each touch approached straight along its outward radial line from ``length`` out."""
    out = (obs.contact_point - np.array(CENTRE)) / R
    return replace(obs, approach_start=obs.contact_point + length * out)


def test_touches_without_approach_starts_draw_exactly_what_they_drew_before(obs):
    config = SamplerConfig(path_points=2048)
    data = TactileData.from_observations(obs, config)
    assert data.tube_start is None and approach_tubes(obs) is None
    a = data.sample(config, torch.Generator().manual_seed(3))
    b = data.sample(replace(config, path_points=0), torch.Generator().manual_seed(3))
    assert len(a.free_points) == config.free_points
    assert torch.equal(a.free_points, b.free_points) and torch.equal(a.surface, b.surface)


def test_tube_points_lie_in_the_swept_tubes_outside_the_sphere(obs):
    paths = _with_paths(obs, 0.03)
    near, far, radius = approach_tubes(paths)
    assert len(near) == len(obs) and radius == 0.5 * 0.015  # half the Mini's 1.5 cm side
    assert np.allclose(np.linalg.norm(near - paths.contact_point, axis=1), APPROACH_CLEARANCE)
    config = SamplerConfig(path_points=4096)
    data = TactileData.from_observations(paths, config)
    free = data.sample(config, torch.Generator().manual_seed(0)).free_points
    assert len(free) == config.free_points + 4096
    tube = free[config.free_points:].double().numpy()
    dist = np.linalg.norm(tube - np.array(CENTRE), axis=1)
    assert dist.min() > R  # a tube never enters the object it approached
    assert dist.max() > R + 0.02  # and reaches well beyond the sensor's 1 cm slab


def test_tubes_are_cut_to_the_touches_reach(obs):
    near, far, _ = approach_tubes(_with_paths(obs, 10.0))  # from 10 m away
    centre, radius = obs.bounding_sphere()
    assert np.linalg.norm(far - centre, axis=1).max() <= 1.5 * radius + 1e-9
