"""SDEdit with the prior (``sdedit``, ``PriorGuidance.edit``) and warm starts across image sides."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from tiny_prior import TINY, VOCAB, tiny_model

from reconstruct.guidance.prior import (
    PriorGuidance,
    PriorModel,
    linear_alphas_cumprod,
    sdedit,
    to_prior_input,
)
from reconstruct.guidance.prior.train import warm_start
from reconstruct.guidance.sds import guided_eps_fn

AC = linear_alphas_cumprod(1000)


@pytest.mark.parametrize("steps", [1, 4])
def test_sdedit_lands_on_the_data_of_an_oracle_model(steps: int) -> None:
    """Data concentrated on one image: its exact noise estimate denoises to that image from any
    start, in any number of steps."""
    target = torch.full((1, 3, 8, 8), -0.3)

    def oracle(x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        a = AC[t].reshape(-1, 1, 1, 1)
        return (x - a.sqrt() * target) / (1 - a).sqrt()

    x0 = torch.rand(3, 3, 8, 8) * 2 - 1
    out = sdedit(x0, torch.tensor([100, 500, 900]), torch.randn(3, 3, 8, 8), oracle, AC, steps)
    assert float((out - target).abs().max()) < 1e-4


def test_sdedit_follows_the_probability_flow_of_gaussian_data() -> None:
    """x0 ~ N(0, v): the flow maps x_t to x_t sqrt(v / (a v + 1 - a)); many steps land there,
    one step (the one-step estimate E[x0 | x_t]) does not."""
    v = 0.04

    def eps_fn(x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        a = AC[t].reshape(-1, 1, 1, 1)
        return (1 - a).sqrt() * x / (a * v + 1 - a)

    t = torch.tensor([200, 500, 800])
    z = torch.randn(3, 1, 4, 4, generator=torch.Generator().manual_seed(2))
    a = AC[t].reshape(-1, 1, 1, 1)
    exact = (1 - a).sqrt() * z * (v / (a * v + 1 - a)).sqrt()  # x0 = 0, noise z
    many = sdedit(torch.zeros_like(z), t, z, eps_fn, AC, 200)
    one = sdedit(torch.zeros_like(z), t, z, eps_fn, AC, 1)
    err_many, err_one = float((many - exact).abs().max()), float((one - exact).abs().max())
    assert err_many < 0.04 * float(exact.abs().max()) and err_one > 4 * err_many


def test_prior_edit_replays_its_draws_and_keeps_the_image_size() -> None:
    m = tiny_model(2)
    with torch.no_grad():  # zero-initialised convolutions made random: the prompt matters
        for name, p in m.unet.named_parameters():
            if name.endswith("conv2.weight") or name == "out.2.weight":
                p.normal_(0, 0.1)
    guid = PriorGuidance(model=m)
    images = torch.rand(2, 3, 32, 32)
    out = guid.edit(images, "a mug", (0.3, 0.6), 3, torch.Generator().manual_seed(4), scale=2.0)
    assert out.shape == images.shape and 0.0 <= float(out.min()) <= float(out.max()) <= 1.0
    g = torch.Generator().manual_seed(4)  # documented order: the timesteps, then the noise
    t = torch.randint(30, 61, (2,), generator=g)  # TINY has 100 timesteps
    noise = torch.randn(2, 3, 16, 16, generator=g)
    eps = guided_eps_fn(m, m.embed(["a mug"]), m.embed([""]), 2, 2.0, "standard")
    small = sdedit(to_prior_input(images, 16), t, noise, eps, m.alphas_cumprod, 3)
    expected = torch.nn.functional.interpolate((small + 1) / 2, size=(32, 32), mode="bilinear")
    torch.testing.assert_close(out, expected)
    assert not torch.allclose(out, guid.edit(images, "an airplane", (0.3, 0.6), 3,
                                             torch.Generator().manual_seed(4), scale=2.0))


def test_warm_start_across_image_sides_copies_every_weight() -> None:
    init = tiny_model(seed=3)
    wide = PriorModel(dataclasses.replace(TINY, resolution=32), VOCAB)
    warm_start(wide, init)
    old, new = init.state_dict(), wide.state_dict()
    assert old.keys() == new.keys() and all(torch.equal(old[k], new[k]) for k in old)
    x, t = torch.randn(1, 3, 32, 32), torch.tensor([40])
    with torch.no_grad():  # the same convolutions: the same output on the same input
        torch.testing.assert_close(wide(x, t, wide.embed(["a mug"])),
                                   init(x, t, init.embed(["a mug"])))
