"""Stage 1, ``tactile-only`` and ``touchanything``: sphere fit, real record, guidance wiring."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh
from analytic_touches import SENSOR, sphere_touches

from reconstruct.methods import touchanything as ta_module
from reconstruct.methods.stage1 import (
    Stage1Config,
    extract_stage1,
    fit_stage1,
    make_field,
    torch_threads,
)
from reconstruct.methods.tactile_only import TactileOnlyConfig, TactileOnlyMethod, contact_distance
from reconstruct.methods.touchanything import TouchAnythingConfig, TouchAnythingMethod
from reconstruct.observations import TactileObservations
from reconstruct.render import get_profile, inv_s_from_variance, orbit_cameras, render_normal_maps
from tactbench.errors import TactbenchError

DATA = Path(__file__).resolve().parents[3] / ".." / "shared" / "data" / "touchanything_sample"
R, CENTRE = 0.05, np.array([0.02, 0.1, -0.03])
SMALL = dataclasses.replace(Stage1Config(), rays=256, normal_rays=64, free_points=256,
                            eikonal_points=128, init_steps=0, init="sphere", resolution=32,
                            log_every=1)


@pytest.fixture(scope="module")
def obs() -> TactileObservations:
    return TactileObservations.from_touches(sphere_touches(R, CENTRE, k=20), SENSOR.to_dict())


def test_fitting_sphere_touches_recovers_the_radius(obs):
    cfg = dataclasses.replace(Stage1Config.profile("cpu-fast"), init_steps=100, steps=250,
                              resolution=96)
    with torch_threads(1):
        field, bound, hist = fit_stage1(obs, None, "a ball", cfg, seed=3)
        mesh = extract_stage1(field, bound, cfg)
    assert np.linalg.norm(bound.centre - CENTRE) < 0.1 * R  # from the touches only
    radius = np.linalg.norm(mesh.vertices - CENTRE, axis=1)
    # measured: median 0.65 mm short, 95th percentile 3.2 mm: between the touched patches (19 %
    # of the sphere) the surface stays near the hull's chords
    assert abs(np.median(radius) - R) < 1e-3
    assert np.percentile(np.abs(radius - R), 95) < 4e-3
    assert mesh.is_watertight and len(mesh.split(only_watertight=False)) == 1
    assert hist[-1]["sdf"] < hist[1]["sdf"]  # the touch residual fell after the hull fit


def test_fit_is_seeded_and_restores_threads(obs):
    cfg = dataclasses.replace(SMALL, steps=3)
    before = torch.get_num_threads()
    with torch_threads(1):
        assert torch.get_num_threads() == 1
        a = fit_stage1(obs, None, "", cfg, seed=5)[0].state_dict()
        b = fit_stage1(obs, None, "", cfg, seed=5)[0].state_dict()
        c = fit_stage1(obs, None, "", cfg, seed=6)[0].state_dict()
    assert torch.get_num_threads() == before
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not torch.equal(a["encoding.table"], c["encoding.table"])


def test_profiles_are_documented_and_distinct():
    fast, paper = Stage1Config.profile("cpu-fast"), Stage1Config.profile("paper")
    assert (paper.steps, paper.warmup_steps, paper.rays, paper.w_depth, paper.w_sdf) == (
        7000, 1000, 16384, 20.0, 12000.0)
    assert paper.w_normal == (0.1, 4.0) and paper.normal_ramp_steps == 6000
    assert (paper.w_eikonal, paper.w_sds, paper.views, paper.render_size) == (0.5, 0.01, 8, 64)
    assert fast.steps < paper.steps and fast.init == "hull"
    assert set(TactileOnlyConfig.profiles()) == set(TouchAnythingConfig.profiles()) == {
        "cpu-fast", "paper"}
    assert TouchAnythingConfig.profile("cpu-fast").stage1.sds_grad_ratio == 0.3
    # each backend its own guidance profile unless one is named
    from reconstruct.guidance import GuidanceConfig

    ta = TouchAnythingConfig()
    assert ta.resolved_guidance_profile == "prior-cpu-fast"
    assert GuidanceConfig.profile(ta.resolved_guidance_profile).guidance_scale == 1.5
    assert dataclasses.replace(ta, guidance="sd").resolved_guidance_profile == "cpu-fast"
    assert TouchAnythingConfig.profile("paper").resolved_guidance_profile == "paper"
    with pytest.raises(TactbenchError, match="unknown guidance profile"):
        TouchAnythingConfig(guidance_profile="nope")
    with pytest.raises(TactbenchError, match="bad stage-1 config"):
        Stage1Config(normal_rays=10, rays=5)


@pytest.mark.skipif(not DATA.is_dir(), reason="real TouchAnything sample not present")
def test_tactile_only_surface_passes_through_the_real_touches():
    from tactbench.dataset.ta_record import read_record

    rec = read_record(DATA)
    real = TactileObservations.from_touches(rec.touches, rec.sensor.to_dict())
    assert len(real) == 20
    # a short cpu-fast run (the full profile: median 0.09 mm, 90th percentile 0.28 mm, ~40 s)
    fast = Stage1Config.profile("cpu-fast")
    cfg = TactileOnlyConfig(stage1=dataclasses.replace(fast, init_steps=100, steps=250,
                                                       resolution=96))
    mesh = TactileOnlyMethod().reconstruct(real, "a camera", 0, cfg)
    assert not mesh.metadata.get("notes")  # no fallback
    dist = contact_distance(mesh, real, n=3000, seed=1)
    # measured: median 0.14 mm, 90th percentile 0.43 mm, max 1.2 mm. Marching cubes at 96 over
    # the touch-fitted cube (2 x 0.14 m) has 2.9 mm voxels; the bound allows ~3x the measured
    # median, well under the 1 mm a touch localises the surface to.
    assert np.median(dist) < 0.5e-3
    assert np.percentile(dist, 90) < 1.5e-3


def test_touchanything_without_a_prior_stops_before_optimising(obs, monkeypatch):
    def boom(*args, **kwargs):
        raise AssertionError("optimisation started")

    monkeypatch.setattr(ta_module, "fit_stage1", boom)
    cfg = dataclasses.replace(TouchAnythingConfig.profile("cpu-fast"),
                              prior_weights="/no/such/prior.pt")
    with pytest.raises(TactbenchError) as err:
        TouchAnythingMethod().reconstruct(obs, "a ball", 0, cfg)
    msg = str(err.value)
    assert "\n" not in msg and "'/no/such/prior.pt' not found" in msg
    assert "--guidance sd --sd-model DIR" in msg and "tactile-only" in msg
    with pytest.raises(TactbenchError, match="needs --sd-model"):
        TouchAnythingMethod.check(dataclasses.replace(cfg, guidance="sd"))
    with pytest.raises(TactbenchError, match="is not a folder"):
        TouchAnythingMethod.check(dataclasses.replace(cfg, guidance="sd", sd_model="/no/dir"))
    TouchAnythingMethod.check(dataclasses.replace(cfg, guidance="none"))  # no error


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
                 str(tmp_path / "res"), "--set", "prior_weights=/no/such/prior.pt",
                 "--no-figure", "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("error:") == 1 and "--method tactile-only" in err
    assert "Traceback" not in err and not (tmp_path / "res" / "hull").exists()  # no job ran


def test_touchanything_sds_gradient_reaches_the_field(obs):
    pytest.importorskip("diffusers")
    pytest.importorskip("transformers")
    from reconstruct.guidance import GuidanceConfig, StableDiffusionGuidance
    from reconstruct.guidance.tiny_sd import tiny_sd_components

    sd = StableDiffusionGuidance(components=tiny_sd_components(16),
                                 config=GuidanceConfig.profile("cpu-fast"), resolution=16,
                                 device="cpu")
    stage1 = dataclasses.replace(SMALL, steps=4, warmup_steps=2, views=2, render_size=16,
                                 w_sds=1.0, sds_grad_ratio=0.3)
    cfg = TouchAnythingConfig(stage1=stage1, guidance="sd", sd_model="(injected)")
    with torch_threads(1):
        _, _, hist = fit_stage1(obs, sd, "a ball", stage1, seed=0)
        mesh = TouchAnythingMethod(guidance=sd).reconstruct(obs, "a ball", 0, cfg)
    guided = [h for h in hist if "grad_sds" in h]
    assert [h["step"] for h in guided] == [2, 3]  # guidance only after the warm-up
    for h in guided:
        assert h["grad_sds"] > 0 and h["grad_tactile"] > 0
        applied = h["sds_scale"] * h["grad_sds"]
        assert applied <= 0.3 * h["grad_tactile"] * (1 + 1e-6)  # the PLATFORM.md guard
    assert len(mesh.faces) > 0 and "sds_scale_last" in mesh.metadata["stage1"]
    # and directly: the SDS loss of rendered normal maps has a gradient on the hash table
    field, bound = make_field(obs, SMALL, seed=0)
    g = torch.Generator().manual_seed(0)
    cams, k = orbit_cameras(bound, 2, g, size=16)
    img = render_normal_maps(field, cams, k, 16, inv_s_from_variance(torch.tensor(0.3),
                             bound.radius), get_profile("cpu-fast"), bound, g)
    sd(img, "a ball", 0, g).loss.backward()
    assert float(field.encoding.table.grad.abs().sum()) > 0
    assert all(float(p.grad.abs().sum()) > 0 for p in field.mlp.parameters())


class _AnyGradient:
    """A guidance whose loss is the mean rendered normal map times a huge factor."""

    name = "test"

    def __call__(self, images, prompt, step, generator=None):
        return type("Out", (), {"loss": images.mean() * 1e6, "t": torch.zeros(1)})()


def test_separate_sds_optimiser_bounds_each_parameters_step(obs):
    """With sds_lr_factor f the prior moves any parameter by at most f x its learning rate per
    step (Adam's first step is lr x sign), however large its gradient; tactile steps unchanged."""
    f = 0.05
    cfg = dataclasses.replace(SMALL, steps=3, warmup_steps=2, views=1, render_size=8,
                              w_sds=1.0, sds_lr_factor=f, lr_decay=1.0)
    with torch_threads(1):
        plain, _, _ = fit_stage1(obs, None, "a ball", cfg, seed=0)
        guided, _, hist = fit_stage1(obs, _AnyGradient(), "a ball", cfg, seed=0)
    lrs = {id(p): g["lr"] for g in guided.param_groups(cfg.lr_grid, cfg.lr_net)
           for p in g["params"]}
    moved = 0.0
    for (name, a), b in zip(plain.named_parameters(), guided.parameters(), strict=True):
        step = (a - b).abs().max().item()
        assert step <= f * lrs[id(b)] * (1 + 1e-4) + 1e-7, name
        moved = max(moved, step / (f * lrs[id(b)]))
    assert moved > 0.5  # the prior did move something by about its bound
    assert [h["step"] for h in hist if "sds" in h] == [2]


class _Recorder(_AnyGradient):
    def __init__(self) -> None:
        self.images: list[torch.Tensor] = []

    def __call__(self, images, prompt, step, generator=None):
        self.images.append(images.detach().clone())
        return super().__call__(images, prompt, step, generator)


def test_guidance_renders_use_pixel_wide_normals_never_finer_than_the_field(obs):
    cfg = dataclasses.replace(SMALL, steps=2, warmup_steps=1, views=2, render_size=16,
                              w_sds=1.0)
    maps = {}
    for px in (0.0, 1e-6, 2.0):
        rec = _Recorder()
        with torch_threads(1):
            fit_stage1(obs, rec, "a ball", dataclasses.replace(cfg, guidance_normal_px=px), 0)
        maps[px] = rec.images[0]
    torch.testing.assert_close(maps[1e-6], maps[0.0])  # floored at the field's own step
    assert (maps[2.0] - maps[0.0]).abs().max() > 1e-3


def test_touch_weight_ramps_from_near_to_far():
    from scipy.spatial import cKDTree

    from reconstruct.methods.stage1_guidance import touch_weight

    tree = cKDTree(np.zeros((1, 3)))
    pts = np.array([[0.002, 0, 0], [0.01, 0, 0], [0.02, 0, 0], [0.0, 0, 0]])
    w = touch_weight(pts, np.array([True, True, True, False]), tree, 0.005, 0.015)
    np.testing.assert_allclose(w, [0.0, 0.5, 1.0, 1.0])  # background pixels keep weight 1


def test_touch_mask_keeps_the_sds_gradient_off_the_touched_surface(obs):
    """With a mask wider than the object, no gradient leaves the opaque (surface) pixels; the
    image the prior sees is unchanged, and without the mask those pixels do carry gradient."""
    from scipy.spatial import cKDTree

    from reconstruct.methods.stage1_guidance import guidance_images
    from reconstruct.render import object_fov, render_pinhole

    field, bound = make_field(obs, SMALL, seed=0)
    neus = get_profile(SMALL.render_profile)
    inv_s = inv_s_from_variance(torch.tensor(neus.variance_init), bound.radius)
    cfg = dataclasses.replace(SMALL, views=2, render_size=16)
    cams, k = orbit_cameras(bound, 2, torch.Generator().manual_seed(3), size=16,
                            fov_deg=object_fov(cfg.bound_margin))
    with torch.no_grad():
        opaque = render_pinhole(field, cams, k, 16, 16, inv_s, neus, bound)["opacity"] > 0.5
    opaque = opaque[:, None].float()
    grads = {}
    for name, mask in (("plain", (0.0, 0.0)), ("masked", (1e3, 2e3))):
        c = dataclasses.replace(cfg, sds_touch_mask=mask)
        img = guidance_images(field, bound, inv_s, neus, c, torch.Generator().manual_seed(3),
                              cKDTree(obs.points))
        grads[name] = (img.detach(), torch.autograd.grad((img * opaque).sum(),
                                                         field.encoding.table))
    torch.testing.assert_close(grads["masked"][0], grads["plain"][0])
    assert opaque.sum() > 20
    assert float(grads["plain"][1][0].abs().sum()) > 0
    assert float(grads["masked"][1][0].abs().sum()) == 0.0
