"""The Stable Diffusion backend on tiny random components (conftest): no download."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import torch

from reconstruct.guidance import (
    Guidance,
    SDSConfig,
    StableDiffusionGuidance,
    load_sd_components,
    make_guidance,
)
from tactbench.errors import TactbenchError

RES = 16  # conftest.RESOLUTION: VAE factor 2 -> 8x8 latents


def _guidance(make, config=None, **kwargs) -> StableDiffusionGuidance:
    return StableDiffusionGuidance(config=config, components=make(**kwargs.pop("build", {})),
                                   device="cpu", resolution=RES, **kwargs)


def _independent_grad(guid: StableDiffusionGuidance, z: torch.Tensor, prompt: str, seed: int,
                      t_range: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor]:
    """w(t) (eps_hat - eps) / B from the components directly (same generator order: t, noise)."""
    g = torch.Generator().manual_seed(seed)
    t = torch.randint(t_range[0], t_range[1] + 1, (z.shape[0],), generator=g)
    noise = torch.randn(z.shape, generator=g)
    x_t = guid.scheduler.add_noise(z.detach(), noise, t)
    tok = guid.tokenizer
    ids = tok([prompt, ""], padding="max_length", max_length=tok.model_max_length,
              truncation=True, return_tensors="pt").input_ids
    with torch.no_grad():
        emb = guid.text_encoder(ids)[0]
        b = z.shape[0]
        eps_t = guid.unet(x_t, t, encoder_hidden_states=emb[:1].expand(b, -1, -1)).sample
        eps_u = guid.unet(x_t, t, encoder_hidden_states=emb[1:].expand(b, -1, -1)).sample
    ab = guid.scheduler.alphas_cumprod[t].view(-1, 1, 1, 1)
    if guid.scheduler.config.prediction_type == "v_prediction":
        eps_t = ab.sqrt() * eps_t + (1 - ab).sqrt() * x_t
        eps_u = ab.sqrt() * eps_u + (1 - ab).sqrt() * x_t
    c = guid.config
    eps_hat = (eps_t + c.guidance_scale * (eps_t - eps_u) if c.cfg_form == "threestudio"
               else eps_u + c.guidance_scale * (eps_t - eps_u))
    w = ab.sqrt() * (1 - ab)  # fantasia3d
    return w * (eps_hat - noise) / z.shape[0], t


def _latent_grad(guid, z0, prompt="a mug", step=0, seed=1):
    z = z0.clone().requires_grad_()
    out = guid.latent_sds(z, prompt, step, torch.Generator().manual_seed(seed))
    out.loss.backward()
    return z.grad, out


def test_shapes_dtypes_and_prompt_cache(make_tiny_sd) -> None:
    guid = _guidance(make_tiny_sd)
    assert isinstance(guid, Guidance) and guid.name == "sd"
    assert guid.dtype == torch.float32 and guid.device.type == "cpu"
    images = torch.rand(3, 3, 12, 20)  # any size: resized to RES x RES
    z = guid.encode_images(images, torch.Generator().manual_seed(0))
    assert z.shape == (3, 4, RES // 2, RES // 2)
    out = guid(images, "a bowl", 0, torch.Generator().manual_seed(0))
    assert out.loss.shape == () and out.loss.dtype == torch.float32
    assert out.t.shape == (3,) and out.t.dtype == torch.long and out.weight.shape == (3,)
    assert out.info["resolution"] == RES and out.grad_norm > 0
    text, uncond = guid.prompt_embeddings("a bowl")
    assert text.shape == uncond.shape == (1, 16, 32) and not torch.allclose(text, uncond)
    assert guid.prompt_embeddings("a bowl")[0] is text  # encoded once per prompt
    with pytest.raises(ValueError, match=r"\(B, 3, H, W\)"):
        guid.encode_images(torch.rand(3, 12, 20))


@pytest.mark.parametrize("prediction_type", ["epsilon", "v_prediction"])
def test_latent_gradient_equals_weighted_residual(make_tiny_sd, prediction_type) -> None:
    guid = _guidance(make_tiny_sd, build={"prediction_type": prediction_type})
    z0 = torch.randn(2, 4, 8, 8, generator=torch.Generator().manual_seed(4))
    grad, out = _latent_grad(guid, z0, "a mug", step=0, seed=11)
    expected, t = _independent_grad(guid, z0, "a mug", 11, (50, 500))
    assert torch.equal(out.t, t)
    err = float((grad - expected).norm() / expected.norm())
    assert err < 1e-4, err
    assert out.grad_norm == pytest.approx(float(expected.norm()), rel=1e-4)
    # loss value = 0.5 ||w (eps_hat - eps)||^2 / B = 0.5 * B * ||grad||^2
    assert float(out.loss.detach()) == pytest.approx(0.5 * 2 * float(expected.pow(2).sum()),
                                                     rel=1e-4)
    ab = guid.scheduler.alphas_cumprod[t]
    torch.testing.assert_close(out.weight, ab.sqrt() * (1 - ab))


def test_guidance_scale_acts_linearly_as_cfg_says(make_tiny_sd) -> None:
    comps = make_tiny_sd()
    z0 = torch.randn(2, 4, 8, 8, generator=torch.Generator().manual_seed(2))
    grads = {}
    for form, s in [("threestudio", 0.0), ("threestudio", 1.0), ("threestudio", 35.0),
                    ("standard", 1.0), ("standard", 36.0)]:
        config = SDSConfig(guidance_scale=s, cfg_form=form)
        guid = StableDiffusionGuidance(config=config, components=comps, device="cpu",
                                       resolution=RES)
        grads[form, s] = _latent_grad(guid, z0, seed=3)[0]
    g0, g1, g35 = grads["threestudio", 0.0], grads["threestudio", 1.0], grads["threestudio", 35.0]
    delta = g1 - g0  # = w (eps_text - eps_uncond) / B
    assert float(delta.norm()) > 1e-3 * float(g0.norm())  # the prompt matters
    err = float((g35 - g0 - 35.0 * delta).norm() / (35.0 * delta).norm())
    assert err < 1e-4, err
    # standard CFG with s + 1 is threestudio's s; standard 1 is the text prediction alone
    torch.testing.assert_close(grads["standard", 36.0], g35, rtol=1e-4, atol=1e-7)
    torch.testing.assert_close(grads["standard", 1.0], g0, rtol=1e-4, atol=1e-7)


def test_timesteps_respect_bounds_before_and_after_annealing(make_tiny_sd) -> None:
    guid = _guidance(make_tiny_sd)
    z = torch.randn(48, 4, 8, 8)
    g = torch.Generator().manual_seed(0)
    for step, (lo, hi) in [(0, (50, 500)), (3000, (35, 350)), (6000, (20, 200)),
                           (9000, (20, 200))]:
        ts = torch.cat([guid.latent_sds(z, "a jar", step, g).t for _ in range(2)])
        assert int(ts.min()) >= lo and int(ts.max()) <= hi, (step, ts.min(), ts.max())
        span = hi - lo
        assert int(ts.min()) < lo + 0.1 * span and int(ts.max()) > hi - 0.1 * span
        out = guid.latent_sds(z[:1], "a jar", step, g)
        assert (out.info["t_min"], out.info["t_max"]) == (lo, hi)


def test_gradients_reach_the_images_through_the_vae(make_tiny_sd) -> None:
    guid = _guidance(make_tiny_sd)
    base = torch.rand(2, 3, 24, 24, generator=torch.Generator().manual_seed(6))
    images = base.clone().requires_grad_()
    out = guid(images, "a camera", 100, torch.Generator().manual_seed(8))
    out.loss.backward()
    assert images.grad is not None and images.grad.shape == images.shape
    assert torch.isfinite(images.grad).all() and float(images.grad.abs().sum()) > 0
    # chain rule: d loss / d images = J_encode^T (w (eps_hat - eps) / B), same draws
    g = torch.Generator().manual_seed(8)
    x = base.clone().requires_grad_()
    z = guid.encode_images(x, g)  # latent sample first, then t and noise
    zl = z.detach().requires_grad_()
    guid.latent_sds(zl, "a camera", 100, g).loss.backward()
    (vjp,) = torch.autograd.grad(z, x, grad_outputs=zl.grad)
    torch.testing.assert_close(images.grad, vjp, rtol=1e-5, atol=1e-9)


def test_fp16_path_keeps_float32_loss(make_tiny_sd) -> None:
    guid = _guidance(make_tiny_sd, dtype=torch.float16)
    assert guid.unet.dtype == torch.float16
    images = torch.rand(2, 3, RES, RES, requires_grad=True)
    out = guid(images, "a bottle", 0, torch.Generator().manual_seed(0))
    out.loss.backward()
    assert out.loss.dtype == torch.float32 and torch.isfinite(out.loss.detach())
    assert images.grad.dtype == torch.float32 and torch.isfinite(images.grad).all()
    assert out.info["dtype"] == "float16"


def test_loads_a_saved_folder_and_matches_injected_components(make_tiny_sd, tmp_path) -> None:
    comps = make_tiny_sd(seed=7)
    for sub in ("unet", "vae", "text_encoder", "tokenizer", "scheduler"):
        getattr(comps, sub).save_pretrained(tmp_path / sub)
    loaded = make_guidance("sd", sd_model=str(tmp_path), device="cpu", resolution=RES)
    injected = StableDiffusionGuidance(components=make_tiny_sd(seed=7), device="cpu",
                                       resolution=RES)
    images = torch.rand(2, 3, RES, RES, generator=torch.Generator().manual_seed(1))
    a = loaded(images, "a guitar", 0, torch.Generator().manual_seed(2))
    b = injected(images, "a guitar", 0, torch.Generator().manual_seed(2))
    assert torch.equal(a.t, b.t)
    torch.testing.assert_close(a.loss, b.loss, rtol=1e-5, atol=0)
    assert dataclasses.asdict(loaded.config) == dataclasses.asdict(SDSConfig())


def test_missing_models_give_one_line_errors(tmp_path: Path) -> None:
    pytest.importorskip("diffusers")
    missing = tmp_path / "no_such_model"
    with pytest.raises(TactbenchError) as info:
        StableDiffusionGuidance(str(missing))
    msg = str(info.value)
    assert "\n" not in msg and str(missing) in msg and "--sd-model" in msg
    partial = tmp_path / "partial"
    (partial / "unet").mkdir(parents=True)
    with pytest.raises(TactbenchError, match="lacks vae/, text_encoder/") as info:
        load_sd_components(partial)
    assert "\n" not in str(info.value)
    weights = tmp_path / "model.safetensors"
    weights.write_bytes(b"")
    with pytest.raises(TactbenchError, match="is a file, not a folder"):
        load_sd_components(weights)
    # a hub id that is not in the local cache, with downloads off (the default)
    with pytest.raises(TactbenchError, match="downloads are off") as info:
        load_sd_components("tactbench-tests/no-such-model")
    assert "\n" not in str(info.value) and "--sd-model" in str(info.value)
    # a folder whose weights are unreadable
    broken = tmp_path / "broken"
    for sub in ("unet", "vae", "text_encoder", "tokenizer", "scheduler"):
        (broken / sub).mkdir(parents=True)
    with pytest.raises(TactbenchError, match="could not load Stable Diffusion unet") as info:
        load_sd_components(broken)
    assert "\n" not in str(info.value)
