"""Pure SDS functions, the config, the generic score_distillation step, `none` and the factory."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from reconstruct.guidance import (
    Guidance,
    NoGuidance,
    SDSConfig,
    anneal_fraction,
    cfg,
    make_guidance,
    sample_timesteps,
    score_distillation,
    sds_grad,
    sds_loss,
    sds_weights,
    timestep_bounds,
)
from tactbench.errors import TactbenchError

PAPER = SDSConfig()


def test_paper_defaults_and_profiles() -> None:
    assert (PAPER.guidance_scale, PAPER.cfg_form, PAPER.weighting) == (35.0, "threestudio",
                                                                      "fantasia3d")
    assert PAPER.min_step == (0.05, 0.02) and PAPER.max_step == (0.50, 0.20)
    assert PAPER.anneal_steps == 6000
    assert SDSConfig.preset("paper") == PAPER
    stage2 = SDSConfig.preset("paper-stage2")
    assert timestep_bounds(0, stage2) == timestep_bounds(10**6, stage2) == (20, 500)
    assert set(SDSConfig.presets()) >= {"cpu-fast", "paper"}
    with pytest.raises(TactbenchError, match="cpu-fast"):
        SDSConfig.preset("fast")


@pytest.mark.parametrize(
    "kwargs, word",
    [
        ({"cfg_form": "classic"}, "cfg_form"),
        ({"weighting": "sjc"}, "weighting"),
        ({"guidance_scale": -1.0}, "negative"),
        ({"min_step": (0.6, 0.02)}, "exceeds"),
        ({"max_step": (0.5, 1.5)}, "fractions"),
        ({"anneal_steps": -5}, "anneal"),
    ],
)
def test_config_rejects_bad_values_in_one_line(kwargs: dict, word: str) -> None:
    with pytest.raises(TactbenchError, match=word) as info:
        SDSConfig(**kwargs)
    assert "\n" not in str(info.value)


def test_annealing_endpoints_and_midpoint() -> None:
    assert timestep_bounds(0, PAPER) == (50, 500)
    assert timestep_bounds(3000, PAPER) == (35, 350)  # linear: halfway between the fractions
    assert timestep_bounds(1500, PAPER) == (42, 425)  # 0.0425 * 1000 floors to 42
    assert timestep_bounds(6000, PAPER) == (20, 200)
    assert timestep_bounds(50_000, PAPER) == (20, 200)
    late = dataclasses.replace(PAPER, anneal_start=1000)
    assert timestep_bounds(500, late) == (50, 500)
    assert timestep_bounds(1000, late) == (50, 500)
    assert timestep_bounds(4000, late) == (35, 350)
    assert anneal_fraction(7000, late) == 1.0
    instant = dataclasses.replace(PAPER, anneal_steps=0)
    assert timestep_bounds(0, instant) == (20, 200)
    # other schedule lengths scale; t_max never reaches num_train_timesteps
    assert timestep_bounds(0, PAPER, num_train_timesteps=100) == (5, 50)
    full = SDSConfig(min_step=(0.0, 0.0), max_step=(1.0, 1.0))
    assert timestep_bounds(0, full) == (0, 999)


def test_sampled_timesteps_stay_inside_inclusive_bounds() -> None:
    g = torch.Generator().manual_seed(3)
    t = sample_timesteps(20_000, 20, 200, g)
    assert t.dtype == torch.long and t.shape == (20_000,)
    assert int(t.min()) == 20 and int(t.max()) == 200  # both ends reachable, nothing outside
    assert abs(float(t.float().mean()) - 110.0) < 1.5  # uniform: mean at the midpoint
    again = sample_timesteps(20_000, 20, 200, torch.Generator().manual_seed(3))
    assert torch.equal(t, again)
    assert torch.equal(sample_timesteps(5, 7, 7, g), torch.full((5,), 7))


def test_weighting_formulas() -> None:
    ab = torch.linspace(0.01, 0.99, 50)
    a = ab.numpy().astype(np.float64)
    np.testing.assert_allclose(sds_weights(ab, "sds").numpy(), 1 - a, rtol=1e-6)
    np.testing.assert_allclose(sds_weights(ab, "fantasia3d").numpy(), np.sqrt(a) * (1 - a),
                               rtol=1e-6)
    assert torch.equal(sds_weights(ab, "uniform"), torch.ones(50))
    # fantasia3d peaks at alpha_bar = 1/3 with value 2 / (3 sqrt 3)
    fine = torch.linspace(0, 1, 30001, dtype=torch.float64)
    w = sds_weights(fine, "fantasia3d")
    assert abs(float(fine[w.argmax()]) - 1 / 3) < 1e-4
    assert abs(float(w.max()) - 2 / (3 * np.sqrt(3))) < 1e-8
    with pytest.raises(ValueError):
        sds_weights(ab, "sjc")


def test_cfg_forms() -> None:
    g = torch.Generator().manual_seed(0)
    eu, et = torch.randn(2, 4, 3, 3, generator=g), torch.randn(2, 4, 3, 3, generator=g)
    assert torch.equal(cfg(eu, et, 0.0, "standard"), eu)
    assert torch.equal(cfg(eu, et, 0.0, "threestudio"), et)
    assert torch.allclose(cfg(eu, et, 1.0, "standard"), et)
    # threestudio's s is standard CFG with s + 1
    assert torch.allclose(cfg(eu, et, 35.0, "threestudio"), cfg(eu, et, 36.0, "standard"),
                          atol=1e-5)
    assert torch.allclose(cfg(eu, et, 35.0, "threestudio"), et + 35 * (et - eu))
    with pytest.raises(ValueError):
        cfg(eu, et, 1.0, "classic")


def test_sds_loss_gradient_is_w_times_residual_over_batch() -> None:
    g = torch.Generator().manual_seed(1)
    z = torch.randn(3, 4, 5, 5, generator=g).requires_grad_()
    eps_hat, eps = torch.randn(3, 4, 5, 5, generator=g), torch.randn(3, 4, 5, 5, generator=g)
    w = torch.rand(3, generator=g)
    loss = sds_loss(z, eps_hat, eps, w)
    loss.backward()
    expected = w.view(-1, 1, 1, 1) * (eps_hat - eps) / 3
    torch.testing.assert_close(z.grad, expected, rtol=1e-6, atol=0)
    # value: the reference form 0.5 * ||z - sg(z - g)||^2 / B
    gr = w.view(-1, 1, 1, 1) * (eps_hat - eps)
    reference = 0.5 * F.mse_loss(z, (z - gr).detach(), reduction="sum") / 3
    torch.testing.assert_close(loss, reference, rtol=1e-5, atol=0)
    # non-finite residuals are zeroed, not propagated
    bad = eps_hat.clone()
    bad[0, 0, 0, 0] = float("nan")
    bad[1, 0, 0, 0] = float("inf")
    gb = sds_grad(bad, eps, w)
    assert torch.isfinite(gb).all() and gb[0, 0, 0, 0] == 0 and gb[1, 0, 0, 0] == 0


def test_score_distillation_generic_step_matches_formula() -> None:
    """A linear noise model with known outputs: checks x_t, the [uncond, cond] order and CFG."""
    alphas = torch.linspace(0.999, 0.01, 1000)
    seen = {}

    def eps_model(x_t: torch.Tensor, t: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        seen.update(x_t=x_t.clone(), t=t.clone())
        return 0.5 * x_t + c.view(-1, 1, 1, 1)  # cond is a class-id-like scalar per sample

    config = SDSConfig(guidance_scale=3.0, weighting="sds", loss_scale=2.0)
    z = torch.randn(4, 2, 3, 3, generator=torch.Generator().manual_seed(5)).requires_grad_()
    cond, uncond = torch.tensor([1.0]), torch.tensor([-1.0])
    out = score_distillation(z, eps_model, alphas, cond, uncond, config, step=0,
                             generator=torch.Generator().manual_seed(9))
    out.loss.backward()

    g = torch.Generator().manual_seed(9)  # documented order: t, then the noise
    t = torch.randint(50, 501, (4,), generator=g)
    noise = torch.randn(z.shape, generator=g)
    ab = alphas[t].view(-1, 1, 1, 1)
    x_t = ab.sqrt() * z.detach() + (1 - ab).sqrt() * noise
    assert torch.equal(out.t, t) and torch.equal(seen["t"], torch.cat([t, t]))
    torch.testing.assert_close(seen["x_t"], torch.cat([x_t, x_t]))
    eps_u, eps_t = 0.5 * x_t - 1.0, 0.5 * x_t + 1.0
    eps_hat = eps_t + 3.0 * (eps_t - eps_u)
    expected = 2.0 * (1 - ab) * (eps_hat - noise) / 4
    torch.testing.assert_close(z.grad, expected, rtol=1e-5, atol=1e-7)
    torch.testing.assert_close(out.weight, 1 - alphas[t])
    assert out.grad_norm == pytest.approx(float(expected.norm()), rel=1e-5)
    assert out.info["t_min"] == 50 and out.info["t_max"] == 500


def test_csd_is_the_guidance_term_alone_without_the_noise() -> None:
    """cfg_form "csd": the gradient is w s (eps_text - eps_uncond), whatever noise was drawn."""
    alphas = torch.linspace(0.999, 0.01, 1000)

    def eps_model(x_t: torch.Tensor, t: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        return 0.5 * x_t + c.view(-1, 1, 1, 1) * x_t.square()

    config = SDSConfig(guidance_scale=3.0, weighting="sds", cfg_form="csd")
    z = torch.randn(4, 2, 3, 3, generator=torch.Generator().manual_seed(5)).requires_grad_()
    out = score_distillation(z, eps_model, alphas, torch.tensor([1.0]), torch.tensor([-1.0]),
                             config, step=0, generator=torch.Generator().manual_seed(9))
    out.loss.backward()
    g = torch.Generator().manual_seed(9)
    t = torch.randint(50, 501, (4,), generator=g)
    ab = alphas[t].view(-1, 1, 1, 1)
    x_t = ab.sqrt() * z.detach() + (1 - ab).sqrt() * torch.randn(z.shape, generator=g)
    expected = (1 - ab) * 3.0 * (2 * x_t.square()) / 4  # eps_text - eps_uncond = 2 x_t^2
    torch.testing.assert_close(z.grad, expected, rtol=1e-5, atol=1e-7)
    assert out.info["cfg_form"] == "csd"


def test_no_guidance_is_a_zero_loss_that_backpropagates() -> None:
    guid = make_guidance("none")
    assert isinstance(guid, NoGuidance) and isinstance(guid, Guidance) and guid.name == "none"
    images = torch.rand(2, 3, 8, 8, requires_grad=True)
    out = guid(images, "a mug", 10)
    assert out.loss.shape == () and float(out.loss.detach()) == 0.0 and out.loss.requires_grad
    assert out.t.shape == (2,) and out.weight.shape == (2,) and out.grad_norm == 0.0
    (images.square().sum() + out.loss).backward()
    torch.testing.assert_close(images.grad, 2 * images.detach())
    nan_images = torch.full((1, 3, 4, 4), float("nan"))
    assert float(guid(nan_images, "", 0).loss) == 0.0


def test_make_guidance_errors_are_one_line() -> None:
    with pytest.raises(TactbenchError, match="not found; train them with `tactbench prior train`"):
        make_guidance("prior", weights="/no/such/prior.pt")
    with pytest.raises(TactbenchError, match="--sd-model"):
        make_guidance("sd")
    with pytest.raises(TactbenchError, match="unknown guidance 'dreamfusion'"):
        make_guidance("dreamfusion")
