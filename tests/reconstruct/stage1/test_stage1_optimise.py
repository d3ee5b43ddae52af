"""reconstruct.stage1.optimise: the fit recovers a sphere, is seeded, and SDS reaches the field."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from sphere_scene import CENTRE, R

from reconstruct.geometry import extract_mesh
from reconstruct.guidance import GuidanceConfig, SDSConfig, ViewConfig
from reconstruct.render import inv_s_from_variance, orbit_cameras, render_normal_maps
from reconstruct.stage1 import (
    Guided,
    InitConfig,
    MeshingConfig,
    OptimiserConfig,
    SamplerConfig,
    Stage1Config,
    fit_stage1,
    make_field,
)
from reconstruct.threads import torch_threads

SMALL = Stage1Config(
    sampler=SamplerConfig(rays=256, normal_rays=64, free_points=256, eikonal_points=128),
    init=InitConfig(kind="sphere", steps=0), meshing=MeshingConfig(resolution=32), log_every=1)


def small(steps: int, lr_decay: float = 0.1) -> Stage1Config:
    return dataclasses.replace(SMALL, optimiser=OptimiserConfig(steps=steps, lr_decay=lr_decay))


def guide(backend, start: int, count: int, size: int, **kw) -> Guided:
    cfg = GuidanceConfig(start=start, weight=1.0, views=ViewConfig(count=count, size=size), **kw)
    return Guided(backend, "a ball", cfg)


def test_fitting_sphere_touches_recovers_the_radius(obs):
    fast = Stage1Config.profile("cpu-fast")
    cfg = dataclasses.replace(fast, init=dataclasses.replace(fast.init, steps=100),
                              optimiser=dataclasses.replace(fast.optimiser, steps=250))
    with torch_threads(1):
        field, bound, hist = fit_stage1(obs, cfg, seed=3)
        mesh = extract_mesh(field.sdf, bound, 96, largest_only=True)
    assert np.linalg.norm(bound.centre - CENTRE) < 0.1 * R  # from the touches only
    radius = np.linalg.norm(mesh.vertices - CENTRE, axis=1)
    # measured: median 0.65 mm short, 95th percentile 3.2 mm: between the touched patches (19 %
    # of the sphere) the surface stays near the hull's chords
    assert abs(np.median(radius) - R) < 1e-3
    assert np.percentile(np.abs(radius - R), 95) < 4e-3
    assert mesh.is_watertight and len(mesh.split(only_watertight=False)) == 1
    assert hist[-1]["sdf"] < hist[1]["sdf"]  # the touch residual fell after the hull fit


def test_fit_is_seeded_and_restores_threads(obs):
    cfg = small(3)
    before = torch.get_num_threads()
    with torch_threads(1):
        assert torch.get_num_threads() == 1
        a = fit_stage1(obs, cfg, seed=5).field.state_dict()
        b = fit_stage1(obs, cfg, seed=5).field.state_dict()
        c = fit_stage1(obs, cfg, seed=6).field.state_dict()
    assert torch.get_num_threads() == before
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not torch.equal(a["encoding.table"], c["encoding.table"])


def test_the_thread_variable_overrides_the_config(monkeypatch):
    monkeypatch.setenv("TACTBENCH_TORCH_THREADS", "2")
    with torch_threads(1) as n:
        assert n == 2 == torch.get_num_threads()
    monkeypatch.setenv("TACTBENCH_TORCH_THREADS", "many")  # not a count: the config's
    with torch_threads(1) as n:
        assert n == 1


def test_sds_gradient_reaches_the_field_and_respects_the_cap(obs):
    pytest.importorskip("diffusers")
    pytest.importorskip("transformers")
    from reconstruct.guidance import StableDiffusionGuidance
    from reconstruct.guidance.tiny_sd import tiny_sd_components

    sd = StableDiffusionGuidance(components=tiny_sd_components(16),
                                 config=SDSConfig.preset("cpu-fast"), resolution=16,
                                 device="cpu")
    with torch_threads(1):
        hist = fit_stage1(obs, small(4), 0, guide(sd, 2, 2, 16, grad_ratio=0.3)).history
    guided = [h for h in hist if "grad_sds" in h]
    assert [h["step"] for h in guided] == [2, 3]  # guidance only after the warm-up
    for h in guided:
        assert h["grad_sds"] > 0 and h["grad_tactile"] > 0
        assert h["sds_scale"] * h["grad_sds"] <= 0.3 * h["grad_tactile"] * (1 + 1e-6)
    # and directly: the SDS loss of rendered normal maps has a gradient on the hash table
    field, bound = make_field(obs, SMALL, seed=0)
    g = torch.Generator().manual_seed(0)
    cams, k = orbit_cameras(bound, 2, g, size=16)
    img = render_normal_maps(field, cams, k, 16, inv_s_from_variance(torch.tensor(0.3),
                             bound.radius), SMALL.renderer, bound, g)
    sd(img, "a ball", 0, g).loss.backward()
    assert float(field.encoding.table.grad.abs().sum()) > 0
    assert all(float(p.grad.abs().sum()) > 0 for p in field.mlp.parameters())


class AnyGradient:
    """A guidance whose loss is the mean rendered normal map times a huge factor."""

    name = "test"

    def __init__(self) -> None:
        self.images: list[torch.Tensor] = []

    def __call__(self, images, prompt, step, generator=None):
        self.images.append(images.detach().clone())
        return type("Out", (), {"loss": images.mean() * 1e6, "t": torch.zeros(1)})()


def test_separate_sds_optimiser_bounds_each_parameters_step(obs):
    """With lr_factor f the prior moves any parameter by at most f x its learning rate per
    step (Adam's first step is lr x sign), however large its gradient; tactile steps unchanged."""
    f, cfg = 0.05, small(3, lr_decay=1.0)
    with torch_threads(1):
        plain = fit_stage1(obs, cfg, seed=0).field
        guided, _, hist = fit_stage1(obs, cfg, 0, guide(AnyGradient(), 2, 1, 8, grad_ratio=0.0,
                                                        lr_factor=f))
    lrs = {id(p): g["lr"] for g in guided.param_groups(cfg.optimiser.lr_grid,
                                                       cfg.optimiser.lr_net)
           for p in g["params"]}
    moved = 0.0
    for (name, a), b in zip(plain.named_parameters(), guided.parameters(), strict=True):
        step = (a - b).abs().max().item()
        assert step <= f * lrs[id(b)] * (1 + 1e-4) + 1e-7, name
        moved = max(moved, step / (f * lrs[id(b)]))
    assert moved > 0.5  # the prior did move something by about its bound
    assert [h["step"] for h in hist if "sds" in h] == [2]


def test_coarse_levels_keep_sds_off_the_finer_levels(obs):
    """With guidance.levels L the SDS gradient moves the table rows of levels < L only: the
    rows of the finer active levels end exactly as in the tactile fit."""
    cfg, levels = small(3, lr_decay=1.0), 2
    with torch_threads(1):
        plain = fit_stage1(obs, cfg, seed=0).field
        guided = fit_stage1(obs, cfg, 0, guide(AnyGradient(), 2, 1, 8, grad_ratio=0.0,
                                               levels=levels)).field
    enc = plain.encoding
    cut, end = enc.offsets[levels], enc.offsets[enc.active]
    a, b = plain.encoding.table.detach(), guided.encoding.table.detach()
    assert enc.active > levels
    assert torch.equal(a[cut:end], b[cut:end])
    assert float((a[:cut] - b[:cut]).abs().max()) > 1e-4


def test_the_none_backend_is_the_tactile_fit(obs):
    from reconstruct.guidance import NoGuidance

    with torch_threads(1):
        a = fit_stage1(obs, small(3), 0).field.state_dict()
        b = fit_stage1(obs, small(3), 0, guide(NoGuidance(), 0, 1, 8)).field.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
