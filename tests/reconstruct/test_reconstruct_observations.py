"""TactileObservations: exact back-projection through the virtual camera, frames, errors."""

from __future__ import annotations

import numpy as np
import pytest

from reconstruct.observations import TactileObservations, VirtualCamera
from tactbench.dataset import TouchSet
from tactbench.errors import TactbenchError
from tactbench.sensor.presets import SensorSpec

TINY = SensorSpec("tiny-mini", rows=24, cols=32, pixel_size=625e-6)  # as in conftest.py


def rotation(seed: int) -> np.ndarray:
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def flat_press(k: int = 2, h: float = 5e-4) -> TouchSet:
    """A flat object face indenting the gel by h over a block of pixels."""
    rows, cols = TINY.rows, TINY.cols
    mask = np.zeros((k, rows, cols), bool)
    mask[:, 5:15, 4:20] = True
    depth = np.where(mask, TINY.camera_offset - h, 0).astype(np.float32)
    normal = np.zeros((k, rows, cols, 3), np.float32)
    normal[mask] = [0, 0, -1]
    pose = np.tile(np.eye(4), (k, 1, 1))
    for i in range(k):
        pose[i, :3, :3] = rotation(i)
        pose[i, :3, 3] = [0.01 * i, -0.02, 0.03]
    return TouchSet(rgb=np.zeros((k, rows, cols, 3), np.uint8),
                    height=np.where(mask, h, 0).astype(np.float32), gel=np.zeros_like(depth),
                    depth=depth, normal=normal, mask=mask, pose=pose,
                    press_depth=np.full(k, h, np.float32),
                    contact_area=np.full(k, mask[0].sum() * TINY.pixel_size**2, np.float32),
                    contact_point=pose[:, :3, 3].copy())


def test_camera_matches_the_sensor_preset():
    cam = VirtualCamera.from_sensor(TINY.to_dict())
    assert np.allclose(cam.K, TINY.intrinsics())
    assert cam.fx == pytest.approx(32.0) and (cam.cx, cam.cy) == (16.0, 12.0)
    # a ray through a pixel centre meets the gel plane (z = offset) at the pixel's centre
    rays = cam.pixel_rays() * cam.offset
    assert np.allclose(rays[3, 7, :2], [(7 + 0.5 - 16) * TINY.pixel_size,
                                        (3 + 0.5 - 12) * TINY.pixel_size], atol=1e-15)


def test_flat_press_back_projects_exactly():
    ts = flat_press()
    h = 5e-4
    obs = TactileObservations.from_touches(ts, TINY.to_dict())
    assert len(obs) == 2 and len(obs.points) == 2 * 10 * 16
    k, r, c = np.nonzero(ts.mask)
    d = TINY.camera_offset - h
    x = d * (c + 0.5 - 16) / 32.0
    y = d * (r + 0.5 - 12) / 32.0
    sensor_pts = np.stack([x, y, np.full_like(x, -h)], axis=1)
    want = np.einsum("nij,nj->ni", ts.pose[k, :3, :3], sensor_pts) + ts.pose[k, :3, 3]
    assert np.allclose(obs.points, want, atol=1e-9)
    assert np.array_equal(obs.point_touch, k)
    want_n = -ts.pose[k, :3, 2]  # sensor -z in the world
    assert np.allclose(obs.point_normals, want_n, atol=1e-6)
    assert np.allclose(obs.normal[ts.mask], want_n, atol=1e-6)
    assert not obs.normal[~ts.mask].any()


def test_rays_reach_the_contact_points():
    ts = flat_press()
    obs = TactileObservations.from_touches(ts, TINY.to_dict())
    origins, dirs, ranges = obs.rays()
    assert np.allclose(origins, ts.pose[:, :3, 3] - TINY.camera_offset * ts.pose[:, :3, 2])
    assert np.allclose(np.linalg.norm(dirs, axis=-1), 1.0)
    k, r, c = np.nonzero(obs.mask)
    hit = origins[k] + ranges[k, r, c, None] * dirs[k, r, c]
    assert np.allclose(hit, obs.points, atol=1e-8)
    assert (ranges[~obs.mask] == 0).all()


def test_simulated_sphere_points_lie_on_the_sphere(sphere_touches, sphere_radius):
    obs = TactileObservations.from_touches(sphere_touches, TINY.to_dict())
    assert len(obs) == 20 and len(obs.points) > 20 * 50
    r = np.linalg.norm(obs.points, axis=1)
    assert np.abs(r - sphere_radius).max() < 2e-4  # faceting of the icosphere + float32 depth
    radial = obs.points / r[:, None]
    assert np.einsum("ij,ij->i", obs.point_normals, radial).min() > 0.99
    c, rad = obs.bounding_sphere()
    assert np.linalg.norm(c) < 0.01 and sphere_radius * 0.8 < rad < sphere_radius * 1.2


def test_subsample_is_seeded():
    obs = TactileObservations.from_touches(flat_press(), TINY.to_dict())
    a, na = obs.subsample(50, 3)
    b, _ = obs.subsample(50, 3)
    assert a.shape == (50, 3) and na.shape == (50, 3) and np.array_equal(a, b)
    assert obs.subsample(10_000, 3)[0] is obs.points


def test_bad_inputs_are_user_errors():
    ts = flat_press()
    with pytest.raises(TactbenchError, match="unknown perception 'unets'"):
        TactileObservations.from_touches(ts, TINY.to_dict(), "unets")
    with pytest.raises(TactbenchError, match="no unet weights for sensor"):  # none shipped
        TactileObservations.from_touches(ts, TINY.to_dict(), "unet")
    with pytest.raises(TactbenchError, match="sensor is 240x320"):
        TactileObservations.from_touches(ts, {**TINY.to_dict(), "rows": 240, "cols": 320})
    with pytest.raises(TactbenchError, match="no usable sensor description"):
        TactileObservations.from_touches(ts, {})
