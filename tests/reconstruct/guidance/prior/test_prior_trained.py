"""The shipped prior (assets/prior/prior.pt): held-out denoising, text conditioning, and SDS
that moves a wrong shape towards the prompted category."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from reconstruct.guidance import SDSConfig
from reconstruct.guidance.prior import PriorGuidance, PriorModel, load_prior
from reconstruct.guidance.prior.data import PriorDataConfig, render_shape_views
from reconstruct.guidance.prior.train import PriorData, validation_loss
from reconstruct.render import NeuSConfig, object_fov, orbit_cameras, render_normal_maps
from tactbench.shapes import train_seeds
from tactbench.shapes.procedural import PRIOR_CATEGORIES

HELD_OUT = list(train_seeds()[-2:])  # never rendered for training (it uses the first 100)
# Measured with the shipped weights (2 threads): held-out noise MSE 0.0150 with the class
# prompt, 0.0168 with the next category's prompt, 0.0155 with the empty prompt, ~1.0 untrained;
# SDS on the squat cylinder (aspect 1.0): "a bottle" 1.24, "a bowl" 0.54, "a can" 2.07.
BOUND_TRAINED = 0.025
RIGHT_VS_WRONG = 0.95
ASPECT_UP, ASPECT_DOWN = 1.1, 0.8


@pytest.fixture(scope="module")
def prior() -> PriorModel:
    torch.set_num_threads(2)
    return load_prior()


def held_out_data(nearness: bool) -> PriorData:
    """4 views of the last two train seeds of every prior category (``nearness``: with the
    fourth channel, for a prior that has it)."""
    cfg = PriorDataConfig(views=4, nearness=nearness)
    rng = np.random.default_rng(123)
    images, captions = [], []
    for cat in PRIOR_CATEGORIES:
        views = [render_shape_views(cat, s, cfg, rng) for s in HELD_OUT]
        images.append(np.stack([v[0] for v in views]))
        captions.append([v[1] for v in views])
    return PriorData(np.stack(images), np.array(captions), PRIOR_CATEGORIES)


@pytest.fixture(scope="module")
def held_out(prior) -> PriorData:
    return held_out_data(prior.config.nearness)


def test_held_out_denoising_error_is_low_and_far_below_the_untrained_model(prior, held_out):
    every = slice(0, len(HELD_OUT))
    trained = validation_loss(prior, held_out, every, "class")
    torch.manual_seed(0)
    untrained = validation_loss(PriorModel(prior.config, prior.vocab).eval(), held_out, every,
                                "class")
    assert 0.9 < untrained < 1.1  # zero-initialised output: predicts no noise
    assert trained < BOUND_TRAINED and trained < 0.2 * untrained


def test_the_right_prompt_denoises_better_than_a_wrong_one(prior, held_out):
    every = slice(0, len(HELD_OUT))
    right = validation_loss(prior, held_out, every, "class")
    wrong = validation_loss(prior, held_out, every, "wrong")
    empty = validation_loss(prior, held_out, every, "empty")
    assert right < RIGHT_VS_WRONG * wrong and right < empty


class Cylinder(torch.nn.Module):
    """Solid upright cylinder (axis +y) with learnable log radius and log half-height."""

    def __init__(self, radius: float, half_height: float) -> None:
        super().__init__()
        self.log_r = torch.nn.Parameter(torch.tensor(float(np.log(radius))))
        self.log_h = torch.nn.Parameter(torch.tensor(float(np.log(half_height))))

    def sdf(self, x: torch.Tensor) -> torch.Tensor:
        r, h = self.log_r.exp(), self.log_h.exp()
        d = torch.stack([x[:, [0, 2]].norm(dim=-1) - r, x[:, 1].abs() - h], dim=-1)
        outside = (d.clamp(min=0).square().sum(-1) + 1e-12).sqrt()  # smooth at 0: no NaN grads
        return outside + d.max(dim=-1).values.clamp(max=0)

    def sdf_and_normal(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        with torch.enable_grad():
            xg = x.detach().requires_grad_(True)
            f = self.sdf(xg)
            (g,) = torch.autograd.grad(f.sum(), xg, create_graph=True)
        return f, torch.nn.functional.normalize(g, dim=-1)

    def aspect(self) -> float:
        return float((self.log_h - self.log_r).detach().exp())


class _Bound:
    centre = np.zeros(3)
    radius = 1.5 * float(np.hypot(0.25, 0.25))


def _sds_fit(prior: PriorModel, prompt: str, steps: int = 40) -> float:
    shape = Cylinder(0.25, 0.25)  # squat: neither a bottle nor a bowl
    guid = PriorGuidance(model=prior, config=SDSConfig.preset("cpu-fast"))
    opt = torch.optim.Adam(shape.parameters(), lr=0.02)
    g = torch.Generator().manual_seed(0)
    for step in range(steps):
        cams, k = orbit_cameras(_Bound, 4, g, size=32, elevation=(-30.0, 30.0),
                                fov_deg=object_fov(1.5))
        img = render_normal_maps(shape, cams, k, 32, 400.0, NeuSConfig(), _Bound, g,
                                 nearness=guid.nearness)
        opt.zero_grad()
        guid(img, prompt, step, g).loss.backward()
        opt.step()
    return shape.aspect()


def test_sds_moves_a_squat_cylinder_towards_the_prompted_category(prior):
    start = Cylinder(0.25, 0.25).aspect()
    tall = _sds_fit(prior, "a bottle")
    flat = _sds_fit(prior, "a bowl")
    assert tall > ASPECT_UP * start and flat < ASPECT_DOWN * start
