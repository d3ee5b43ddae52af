"""The touches as stage-2 rays: the contact rays end on the observed points, the free rays
stop before the gel, the sampling is seeded."""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial import cKDTree

from reconstruct.stage2.touch_rays import TouchRays


def test_contact_rays_end_on_the_observed_points(obs):
    rays = TouchRays.from_observations(obs, 1.5e-3, 1e-2)
    assert len(rays.contact) == len(obs.points)
    p_index = rays.contact % rays.directions.shape[1]
    t = rays.t_obs + rays.t_start[p_index]
    p = rays.directions.reshape(-1, 3)[rays.contact] * t[:, None]
    p += rays.origin[rays.contact // rays.directions.shape[1]]
    np.testing.assert_allclose(p.numpy(), obs.points, atol=1e-8)  # float32 ranges
    assert float(rays.t_start.min()) >= obs.camera.offset - 1e-2
    contact, _ = rays.sample(200, 10, 12, torch.Generator().manual_seed(0))
    ends = contact.origins + contact.t_obs[:, None] * contact.directions
    np.testing.assert_allclose(ends.numpy(), contact.point.numpy())
    assert len(rays.contact) + len(rays.empty) == rays.directions.shape[0] * \
        rays.directions.shape[1]
    assert float((rays.t_free + rays.t_start).min()) >= obs.camera.offset - 1.5e-3


def test_sampling_is_seeded_and_limits_the_touches(obs):
    rays = TouchRays.from_observations(obs, 1.5e-3, 1e-2)
    a, fa = rays.sample(500, 300, 3, torch.Generator().manual_seed(4))
    b, fb = rays.sample(500, 300, 3, torch.Generator().manual_seed(4))
    assert torch.equal(a.point, b.point) and torch.equal(fa.directions, fb.directions)
    assert len(a.origins) == 500 and len(fa.origins) == 300
    _, nearest = cKDTree(obs.points).query(a.point.numpy())
    assert len(np.unique(obs.point_touch[nearest])) <= 3  # the pixels of three touches
