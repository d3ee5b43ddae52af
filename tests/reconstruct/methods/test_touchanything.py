"""The stage-1 plugins ``tactile-only`` and ``touchanything``: real touches, readiness checks."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import trimesh
from analytic_touches import SENSOR, sphere_touches

from reconstruct.guidance import GuidanceConfig
from reconstruct.methods import touchanything as ta_module
from reconstruct.methods.tactile_only import TactileOnlyConfig, TactileOnlyMethod
from reconstruct.methods.touchanything import TouchAnythingConfig, TouchAnythingMethod
from reconstruct.observations import TactileObservations
from reconstruct.stage1 import Stage1Config
from tactbench.errors import TactbenchError

DATA = Path(__file__).resolve().parents[3] / ".." / "shared" / "data" / "touchanything_sample"
R = 0.05


@pytest.fixture(scope="module")
def obs() -> TactileObservations:
    return TactileObservations.from_touches(sphere_touches(R, (0.0, 0.0, 0.0), k=20),
                                            SENSOR.to_dict())


@pytest.mark.skipif(not DATA.is_dir(), reason="real TouchAnything sample not present")
def test_tactile_only_surface_passes_through_the_real_touches():
    from tactbench.dataset.ta_record import read_record

    rec = read_record(DATA)
    real = TactileObservations.from_touches(rec.touches, rec.sensor.to_dict())
    assert len(real) == 20
    # a short cpu-fast run (the full profile: median 0.09 mm, 90th percentile 0.28 mm, ~40 s)
    fast = Stage1Config.profile("cpu-fast")
    short = dataclasses.replace(
        fast, init=dataclasses.replace(fast.init, steps=100),
        optimiser=dataclasses.replace(fast.optimiser, steps=250),
        meshing=dataclasses.replace(fast.meshing, resolution=96))
    mesh = TactileOnlyMethod().reconstruct(real, "a camera", 0, TactileOnlyConfig(stage1=short))
    assert not mesh.metadata.get("notes")  # no fallback
    pts, _ = real.subsample(3000, 1)
    _, dist, _ = trimesh.proximity.closest_point(mesh, pts)
    # measured: median 0.14 mm, 90th percentile 0.43 mm, max 1.2 mm. Marching cubes at 96 over
    # the touch-fitted cube (2 x 0.14 m) has 2.9 mm voxels; the bound allows ~3x the measured
    # median, well under the 1 mm a touch localises the surface to.
    assert np.median(dist) < 0.5e-3
    assert np.percentile(dist, 90) < 1.5e-3


def test_touchanything_without_a_prior_stops_before_optimising(obs, monkeypatch):
    def boom(*args, **kwargs):
        raise AssertionError("optimisation started")

    monkeypatch.setattr(ta_module, "run_stage1", boom)
    cfg = TouchAnythingConfig(guidance=GuidanceConfig(prior_weights="/no/such/prior.pt"))
    with pytest.raises(TactbenchError) as err:
        TouchAnythingMethod().reconstruct(obs, "a ball", 0, cfg)
    msg = str(err.value)
    assert "\n" not in msg and "'/no/such/prior.pt' not found" in msg
    assert "--guidance sd --sd-model DIR" in msg and "tactile-only" in msg

    def with_guidance(**kw) -> TouchAnythingConfig:
        return dataclasses.replace(cfg, guidance=dataclasses.replace(cfg.guidance, **kw))

    with pytest.raises(TactbenchError, match="needs --sd-model"):
        TouchAnythingMethod.check(with_guidance(backend="sd"))
    with pytest.raises(TactbenchError, match="is not a folder"):
        TouchAnythingMethod.check(with_guidance(backend="sd", sd_model="/no/dir"))
    TouchAnythingMethod.check(with_guidance(backend="none"))  # no error


def test_the_harness_reports_a_method_that_cannot_run_once(tmp_path, capsys):
    from tactbench.cli import main
    from tactbench.dataset import DatasetWriter, ObjectRecord

    ball = trimesh.creation.icosphere(3)
    ball.apply_scale(0.5 / np.linalg.norm(ball.extents))  # normalised: diagonal 1
    rec = ObjectRecord(object_id="ball_000", category="ball", prompt="a ball", source="test",
                       seed=0, scale=2 * R * np.sqrt(3), vertices=ball.vertices,
                       faces=ball.faces, touches=sphere_touches(R, (0, 0, 0), k=6))
    path = tmp_path / "ball.h5"
    attrs = {"sensor": SENSOR.to_dict(), "config": {"touches": 6, "seed": 0},
             "calibration": {"kind": "none"}}
    with DatasetWriter(path, attrs) as w:
        w.write(rec)
    code = main(["eval", "--data", str(path), "--method", "hull,touchanything", "--out",
                 str(tmp_path / "res"), "--set", "guidance.prior_weights=/no/such/prior.pt",
                 "--no-figure", "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("error:") == 1 and "--method tactile-only" in err
    assert "Traceback" not in err and not (tmp_path / "res" / "hull").exists()  # no job ran


def test_touchanything_runs_stage_2_after_stage_1(obs):
    from reconstruct.stage2 import Stage2Config
    from tactbench.eval.metrics import touch_surface_error

    fast = Stage1Config.profile("cpu-fast")
    short = dataclasses.replace(
        fast, init=dataclasses.replace(fast.init, steps=50),
        optimiser=dataclasses.replace(fast.optimiser, steps=80),
        meshing=dataclasses.replace(fast.meshing, resolution=48))
    stage2 = Stage2Config(steps=12, resolution=48, contact_rays=1024, free_rays=256, views=2,
                          view_size=32)
    guidance = dataclasses.replace(GuidanceConfig(), start=60)
    cfg = TouchAnythingConfig(stage1=short, guidance=guidance, stage2=stage2)
    mesh = TouchAnythingMethod().reconstruct(obs, "a ball", 0, cfg)
    first = mesh.metadata["stage_meshes"]["stage1"]
    assert mesh.metadata["stage2"]["steps"] == 12 and mesh.metadata["stage2"]["seconds"] > 0
    assert "sds_scale" in mesh.metadata["stage2"]["last"]  # the guidance acted in stage 2
    assert mesh.metadata["stage1"]["prompt"] == "a ball"
    d1, _ = touch_surface_error(first, obs.points, obs.point_normals)
    d2, _ = touch_surface_error(mesh, obs.points, obs.point_normals)
    assert d2 < d1  # stage 2 meets the touches more closely
    only1 = TouchAnythingMethod().reconstruct(
        obs, "a ball", 0, dataclasses.replace(cfg, stage2=Stage2Config(steps=0)))
    assert "stage2" not in only1.metadata
    assert np.array_equal(only1.vertices, first.vertices)
