"""Embedded prior building blocks: vocabulary, text encoder, UNet, schedule, sampler, weight
file, training loop, SDS backend and the training renders (no shipped weights needed)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
import trimesh
from tiny_prior import TINY, VOCAB, tiny_model

from reconstruct.guidance import SDSConfig, make_guidance
from reconstruct.guidance.prior import (
    PriorGuidance,
    PriorModel,
    Vocabulary,
    add_noise,
    ddim_sample,
    linear_alphas_cumprod,
    load_prior,
    save_prior,
    to_prior_input,
)
from reconstruct.guidance.prior.data import render_normal_views, stage1_like_bound
from reconstruct.guidance.prior.train import (
    PriorData,
    PriorTrainConfig,
    train_prior,
    warm_start,
    weights_digest,
)
from reconstruct.guidance.sds import sds_weights
from reconstruct.render import NeuSConfig, object_fov, orbit_cameras, render_normal_maps
from tactbench.errors import TactbenchError


def test_vocabulary_maps_words_unknowns_and_padding() -> None:
    ids = VOCAB.encode(["A tall, TALL bottle!", "", "a teapot"], max_words=5)
    assert ids.shape == (3, 5)
    idx = {w: i for i, w in enumerate(VOCAB.tokens)}
    assert ids[0].tolist() == [idx["a"], idx["tall"], idx["tall"], idx["bottle"], 0]
    assert ids[1].tolist() == [0] * 5 and ids[2].tolist() == [idx["a"], 1, 0, 0, 0]
    assert VOCAB.unknown("a teapot lid") == ["teapot", "lid"]
    assert VOCAB.tokens[:2] == ("<pad>", "<unk>") and len(set(VOCAB.tokens)) == len(VOCAB)


def test_text_encoder_null_vector_and_prompt_sensitivity() -> None:
    m = tiny_model()
    with torch.no_grad():
        e = m.embed(["", "", "a mug", "an airplane", "a mug"])
    assert e.shape == (5, 16) and torch.equal(e[0], e[1])
    torch.testing.assert_close(e[0], m.text.null.detach())
    assert torch.equal(e[2], e[4]) and (e[2] - e[3]).abs().max() > 1e-3


def test_unet_shapes_and_zero_initial_output() -> None:
    m = tiny_model()
    x = torch.randn(3, 3, 16, 16)
    out = m(x, torch.tensor([0, 50, 99]), m.embed(["a mug", "", "an airplane"]))
    assert out.shape == x.shape
    assert float(out.detach().abs().max()) == 0.0  # zero-initialised output: untrained model
    with pytest.raises(RuntimeError):
        m(torch.randn(1, 3, 15, 15), torch.tensor([1]), m.embed([""]))


def test_schedule_noise_and_ddim_with_an_oracle_model() -> None:
    ac = linear_alphas_cumprod(1000)
    assert ac.shape == (1000,) and bool((ac[1:] < ac[:-1]).all())
    assert abs(float(ac[0]) - (1 - 1e-4)) < 1e-7 and float(ac[-1]) < 1e-4
    x0 = torch.rand(2, 3, 8, 8) * 2 - 1
    eps = torch.randn_like(x0)
    xt = add_noise(x0, torch.tensor([0, 999]), eps, ac)
    torch.testing.assert_close(xt[0], ac[0].sqrt() * x0[0] + (1 - ac[0]).sqrt() * eps[0])
    target = torch.full((1, 3, 8, 8), 0.25)

    def oracle(x, t, c):  # the exact noise for data concentrated on `target`
        a = ac[t].reshape(-1, 1, 1, 1)
        return (x - a.sqrt() * target) / (1 - a).sqrt()

    out = ddim_sample(oracle, torch.zeros(1, 4), torch.zeros(1, 4), ac, (2, 3, 8, 8), steps=20,
                      generator=torch.Generator().manual_seed(0))
    assert float((out - target).abs().max()) < 1e-4


def test_weight_file_round_trip_and_clear_errors(tmp_path) -> None:
    m = tiny_model(3)
    save_prior(m, tmp_path / "p.pt", {"train_log": {"steps": 1}})
    back = load_prior(tmp_path / "p.pt")
    assert back.vocab == VOCAB and back.config == TINY
    x, t = torch.randn(2, 3, 16, 16), torch.tensor([3, 70])
    with torch.no_grad():
        torch.testing.assert_close(back(x, t, back.embed(["a mug", ""])),
                                   m(x, t, m.embed(["a mug", ""])))
    with pytest.raises(TactbenchError, match="not found; train them"):
        load_prior(tmp_path / "missing.pt")
    (tmp_path / "bad.pt").write_bytes(b"not a torch file")
    with pytest.raises(TactbenchError, match="unreadable"):
        load_prior(tmp_path / "bad.pt")
    torch.save({"format": "other"}, tmp_path / "other.pt")
    with pytest.raises(TactbenchError, match="not a tactbench prior"):
        load_prior(tmp_path / "other.pt")


def test_prior_guidance_gradient_is_the_sds_formula() -> None:
    m = tiny_model(1)
    with torch.no_grad():  # make the UNet output non-zero
        m.unet.out[-1].weight.normal_(0, 0.1)
    cfg = SDSConfig.preset("cpu-fast")
    guid = make_guidance("prior", model=m, config=cfg)
    assert isinstance(guid, PriorGuidance) and guid.name == "prior"
    images = torch.rand(2, 3, 32, 32, requires_grad=True)
    out = guid(images, "a mug", 0, torch.Generator().manual_seed(5))
    out.loss.backward()
    # replay the same draws to rebuild the expected gradient on the 16x16 prior input
    g = torch.Generator().manual_seed(5)
    n_t = TINY.timesteps
    lo, hi = int(cfg.min_step[0] * n_t), int(cfg.max_step[0] * n_t)
    t = torch.randint(lo, hi + 1, (2,), generator=g)
    assert torch.equal(t, out.t)
    x = to_prior_input(images.detach(), 16).requires_grad_(True)
    noise = torch.randn(x.shape, generator=g)
    a = m.alphas_cumprod[t].reshape(-1, 1, 1, 1)
    with torch.no_grad():
        xt = a.sqrt() * x + (1 - a).sqrt() * noise
        e_u = m(xt, t, m.embed(["", ""]))
        e_c = m(xt, t, m.embed(["a mug", "a mug"]))
    w = sds_weights(m.alphas_cumprod[t], "sds").reshape(-1, 1, 1, 1)
    grad_x = w * (e_u + 7.5 * (e_c - e_u) - noise) / 2
    (x * grad_x).sum().backward()
    torch.testing.assert_close(images.grad, torch.autograd.grad(
        (to_prior_input(images, 16) * grad_x).sum(), images)[0])
    assert out.info["unknown_words"] == [] and guid(images, "a teapot", 0).info[
        "unknown_words"] == ["teapot"]


def test_training_renders_match_the_stage1_renderer_on_a_sphere() -> None:
    """The prior's training images and stage 1's guidance renders agree on the same scene."""
    mesh = trimesh.creation.icosphere(subdivisions=5, radius=0.3)
    bound = stage1_like_bound(mesh, np.random.default_rng(0))
    assert abs(bound.radius - 1.5 * 0.3) < 0.003 and np.abs(bound.centre).max() < 1e-3
    cams, k = orbit_cameras(bound, 3, torch.Generator().manual_seed(0), size=32,
                            fov_deg=object_fov(1.5))
    ours = render_normal_views(mesh, cams.numpy(), k.numpy(), 32, supersample=2)

    class Sphere:
        def sdf(self, x):
            return x.norm(dim=-1) - 0.3

        def sdf_and_normal(self, x):
            return self.sdf(x), torch.nn.functional.normalize(x, dim=-1)

    theirs = render_normal_maps(Sphere(), cams, k, 32, 2000.0, NeuSConfig(), bound)
    theirs = theirs.permute(0, 2, 3, 1).numpy()
    assert ours.shape == theirs.shape == (3, 32, 32, 3)
    centre = ours[:, 15:17, 15:17].reshape(-1, 3)
    np.testing.assert_allclose(centre, [[0.5, 0.5, 1.0]] * len(centre), atol=0.03)
    assert np.all(ours[:, 0, 0] == 1.0)  # white background in the corners
    assert np.mean(np.abs(ours - theirs)) < 0.01 and np.percentile(np.abs(ours - theirs), 99) < 0.3


def test_training_loop_lowers_the_loss_resumes_and_is_seeded(tmp_path) -> None:
    rng = np.random.default_rng(0)
    base = np.full((2, 3, 2, 16, 16, 3), 255, np.uint8)  # 2 categories x 3 shapes x 2 views
    base[0, :, :, 4:12, 6:10] = (128, 128, 255)  # tall box
    base[1, :, :, 6:10, 2:14] = (200, 100, 220)  # wide box
    images = np.clip(base.astype(int) + rng.integers(-3, 4, base.shape), 0, 255).astype(np.uint8)
    data = PriorData(images, np.array([["a tall mug"] * 3, ["a wide airplane"] * 3]),
                     ("mug", "airplane"))
    cfg = PriorTrainConfig(steps=60, batch=8, lr=2e-3, warmup=5, val_shapes=1,
                           checkpoint_every=30, threads=1, model=TINY)
    log = train_prior(data, cfg, tmp_path / "a.pt")
    curve = log["loss_curve_per_100_steps"]
    assert log["steps"] == 60 and len(curve) == 1 and curve[0] < 0.9
    val = log["val_loss"]
    assert val["class"] < 0.5  # an untrained (zero-output) model scores ~1.0
    # a run interrupted after its step-30 checkpoint resumes there and ends identically

    def interrupt(step: int, loss: float) -> None:
        if step == 40:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train_prior(data, cfg, tmp_path / "b.pt", interrupt)
    assert not (tmp_path / "b.pt").exists()
    assert torch.load(tmp_path / "b.pt.ckpt", weights_only=False)["step"] == 30
    log_b = train_prior(data, cfg, tmp_path / "b.pt")
    assert log_b["loss_curve_per_100_steps"] == curve and log_b["val_loss"] == val
    a, b = load_prior(tmp_path / "a.pt"), load_prior(tmp_path / "b.pt")
    for pa, pb in zip(a.parameters(), b.parameters(), strict=True):
        assert torch.equal(pa, pb)
    # a warm start from the trained weights begins where they ended and records them
    short = dataclasses.replace(cfg, steps=20, warmup=2, lr=2e-4)
    warm = train_prior(data, short, tmp_path / "c.pt", init=a)
    cold = train_prior(data, short, tmp_path / "d.pt")
    assert warm["init"] == weights_digest(a) and cold["init"] is None
    assert warm["val_loss"]["class"] < 0.8 * cold["val_loss"]["class"]


def test_warm_start_keeps_weights_and_maps_words_of_a_larger_vocabulary() -> None:
    init = tiny_model(seed=1)
    grown = Vocabulary.from_captions(["a mug", "a tall bottle with a cap", "an airplane",
                                      "a squat teapot"])
    fresh = PriorModel(TINY, grown)
    blank = fresh.text.embed.weight.detach().clone()
    warm_start(fresh, init)
    old, new = init.state_dict(), fresh.state_dict()
    assert all(torch.equal(old[k], new[k]) for k in old if k != "text.embed.weight")
    idx = {w: i for i, w in enumerate(grown.tokens)}
    for i, w in enumerate(VOCAB.tokens):
        assert torch.equal(new["text.embed.weight"][idx[w]], old["text.embed.weight"][i])
    assert torch.equal(new["text.embed.weight"][idx["teapot"]], blank[idx["teapot"]])
    with torch.no_grad():  # known prompts embed exactly as before
        torch.testing.assert_close(fresh.embed(["a tall mug", ""]), init.embed(["a tall mug", ""]),
                                   rtol=0, atol=0)
    other = PriorModel(dataclasses.replace(TINY, text_dim=8), grown)
    with pytest.raises(TactbenchError, match="architecture"):
        warm_start(other, init)


def test_prior_commands_fail_with_one_line(tmp_path, capsys) -> None:
    from tactbench.cli import main

    (tmp_path / "junk.npz").write_bytes(b"junk")
    assert main(["prior", "train", "--data", str(tmp_path / "junk.npz"), "--out",
                 str(tmp_path / "p.pt")]) == 2
    assert main(["prior", "sample", "a mug", "--weights", str(tmp_path / "none.pt")]) == 2
    np.savez(tmp_path / "ok.npz", images=np.zeros((1, 2, 1, 16, 16, 3), np.uint8),
             captions=np.array([["a mug", "a mug"]]), categories=np.array(["mug"]))
    assert main(["prior", "train", "--data", str(tmp_path / "ok.npz"), "--init",
                 str(tmp_path / "none.pt"), "--out", str(tmp_path / "p.pt")]) == 2
    assert main(["prior", "train", "--data", str(tmp_path / "ok.npz"), "--out",
                 str(tmp_path / "ok.npz" / "p.pt")]) == 2  # a folder that cannot exist
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 4 and "not a prior training set" in err[0] and "not found" in err[1]
    assert "'" + str(tmp_path / "none.pt") + "' not found" in err[2]
    assert "cannot write the prior" in err[3] and "--out" in err[3]
    assert not (tmp_path / "p.pt").exists()
