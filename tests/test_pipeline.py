"""End-to-end simulation: determinism, resume, --jobs, dataset contents."""

import json
from dataclasses import replace

import numpy as np
import pytest

from tactbench.dataset import open_dataset
from tactbench.pipeline import GenerateConfig, generate
from tactbench.seeding import object_seed
from tactbench.shapes import resolve_shapes

FIELDS = ("rgb", "height", "gel", "depth", "normal", "mask", "pose", "press_depth",
          "contact_area", "contact_point")


def _config(touches: int = 4, seed: int = 0) -> GenerateConfig:
    base = GenerateConfig(seed=seed)
    return replace(base, contact=replace(base.contact, touches=touches))


def _arrays(path):
    with open_dataset(path) as ds:
        return {oid: ds.read(oid) for oid in ds.object_ids}


def test_generate_contents_and_determinism(tmp_path):
    specs = resolve_shapes("bowl,mug", per_category=1)
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    generate(specs, _config(), a, show_progress=False)
    generate(specs, _config(), b, show_progress=False)
    ra, rb = _arrays(a), _arrays(b)
    assert list(ra) == ["bowl-0000", "mug-0000"]
    for oid in ra:
        t = ra[oid].touches
        assert len(t) == 4
        # the deepest indentation of every touch equals its press depth
        np.testing.assert_allclose(t.height.reshape(4, -1).max(1), t.press_depth, atol=1e-6)
        assert t.rgb.dtype == np.uint8 and t.rgb.shape == (4, 240, 320, 3)
        # the optics changed the image where the gel is deformed
        assert np.all(t.rgb.reshape(4, -1).std(1) > 1.0)
        # contact points lie on the object surface (world = normalised x scale)
        mesh = ra[oid].mesh_world()
        _, dist, _ = mesh.nearest.on_surface(t.contact_point)
        assert dist.max() < 1.5e-3
        for f in FIELDS:
            np.testing.assert_array_equal(getattr(t, f), getattr(rb[oid].touches, f))


def test_different_seed_changes_touches(tmp_path):
    specs = resolve_shapes("jar", per_category=1)
    generate(specs, _config(seed=0), tmp_path / "a.h5", show_progress=False)
    generate(specs, _config(seed=1), tmp_path / "b.h5", show_progress=False)
    pa = _arrays(tmp_path / "a.h5")["jar-0000"].touches.pose
    pb = _arrays(tmp_path / "b.h5")["jar-0000"].touches.pose
    assert not np.allclose(pa, pb)
    assert object_seed(0, "jar-0000") != object_seed(1, "jar-0000")


def test_resume_skips_done_objects_and_jobs_match(tmp_path):
    specs = resolve_shapes("bottle,camera", per_category=1)
    one = tmp_path / "one.h5"
    first = generate(specs[:1], _config(), one, show_progress=False)
    assert [r["object_id"] for r in first] == ["bottle-0000"]
    second = generate(specs, _config(), one, show_progress=False)
    assert [r["object_id"] for r in second] == ["camera-0000"]  # bottle was kept
    two = tmp_path / "two.h5"
    generate(specs, _config(), two, jobs=2, show_progress=False)
    r1, r2 = _arrays(one), _arrays(two)
    assert list(r1) == list(r2) == ["bottle-0000", "camera-0000"]
    for oid in r1:
        for f in FIELDS:
            np.testing.assert_array_equal(getattr(r1[oid].touches, f),
                                          getattr(r2[oid].touches, f))


def test_resume_with_other_settings_is_refused(tmp_path):
    from tactbench.errors import TactbenchError

    specs = resolve_shapes("bowl", per_category=1)
    out = tmp_path / "d.h5"
    generate(specs, _config(touches=3), out, show_progress=False)
    with pytest.raises(TactbenchError, match="different settings"):
        generate(specs, _config(touches=5), out, show_progress=False)


def test_generate_settings_round_trip_through_the_dataset_form() -> None:
    from tactbench.contact import ContactConfig
    from tactbench.errors import TactbenchError
    from tactbench.pipeline import GenerateConfig

    config = GenerateConfig(seed=3, contact=ContactConfig(touches=7, perceive_grid=(12, 16),
                                                          press_depth_range=(5e-4, 1e-3)))
    assert GenerateConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config
    broken = config.to_dict()
    broken["contact"]["sparkle"] = 1
    with pytest.raises(TactbenchError, match="contact.sparkle"):
        GenerateConfig.from_dict(broken)
