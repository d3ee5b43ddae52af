"""TouchSDF-style baseline: SDF samples, decoder, shipped weights, latent fit from touches."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch
import trimesh

from reconstruct.methods.base import Method
from reconstruct.methods.touchsdf.config import (
    ALL_MODEL,
    DecoderConfig,
    SampleConfig,
    TouchSDFConfig,
    TrainConfig,
)
from reconstruct.methods.touchsdf.data import cached_samples, sample_sdf, signed_distance
from reconstruct.methods.touchsdf.fit import fit_code, initial_similarity
from reconstruct.methods.touchsdf.mesh import decode_mesh, grid_mesh
from reconstruct.methods.touchsdf.method import TouchSDFMethod, category_of
from reconstruct.methods.touchsdf.model import (
    Decoder,
    load_model,
    save_model,
    weights_dir,
)
from reconstruct.methods.touchsdf.train import fit_decoder
from reconstruct.observations import TactileObservations
from reconstruct.threads import torch_threads
from tactbench.contact import ContactConfig, simulate_contacts
from tactbench.dataset import TouchSet
from tactbench.errors import TactbenchError
from tactbench.eval.metrics import evaluate_mesh
from tactbench.sensor.presets import SensorSpec
from tactbench.shapes import CATEGORIES, make_shape

TINY = SensorSpec("tiny-mini", rows=24, cols=32, pixel_size=625e-6)  # as in conftest.py
SCALE = 0.2  # metres per normalised unit, as `tactbench generate`
OFFSET = np.array([0.013, -0.021, 0.008])  # an arbitrary world placement the method must find


def world(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    return trimesh.Trimesh(mesh.vertices * SCALE + OFFSET, mesh.faces, process=False)


def touches(mesh: trimesh.Trimesh, k: int, seed: int = 0) -> TouchSet:
    c = simulate_contacts(mesh, OFFSET, TINY, ContactConfig(touches=k), seed=seed)
    return TouchSet.from_contacts(c)


@pytest.fixture(scope="module")
def mug_model():
    return load_model("mug")


# --- data -------------------------------------------------------------------------------------

def test_sdf_samples_are_exact_seeded_and_cached(tmp_path):
    sphere = trimesh.creation.icosphere(5, radius=0.4)
    cfg = SampleConfig(n_samples=4000)
    pts, sdf = sample_sdf(sphere, cfg, 3)
    assert pts.shape == (4000, 3) and sdf.shape == (4000,) and pts.dtype == np.float32
    exact = np.linalg.norm(pts, axis=1) - 0.4
    assert np.abs(sdf - exact).max() < 2e-3  # icosphere facets vs the true sphere
    assert (np.sign(sdf) == np.sign(exact))[np.abs(exact) > 2e-3].all()  # negative inside
    near = np.abs(exact) < 4 * cfg.sigma_large
    assert 0.85 < near.mean() < 0.95  # 90 % jittered surface points, 10 % uniform
    pts2, sdf2 = sample_sdf(sphere, cfg, 3)
    assert np.array_equal(pts, pts2) and np.array_equal(sdf, sdf2)
    a = cached_samples("bowl", 10000, cfg, tmp_path)
    files = list(tmp_path.rglob("*.npz"))
    assert len(files) == 1 and "bowl" in str(files[0])
    b = cached_samples("bowl", 10000, cfg, tmp_path)  # read back
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    bowl = make_shape("bowl", 10000)
    assert np.abs(signed_distance(bowl, a[0][:200]) - a[1][:200]).max() < 1e-6


# --- decoder, training, weights ------------------------------------------------------------

def test_training_lowers_the_loss_and_weights_round_trip(tmp_path):
    sphere = trimesh.creation.icosphere(4, radius=0.3)
    box = trimesh.creation.box((0.5, 0.3, 0.4))
    cfg = TrainConfig(n_shapes=2, steps=300, shapes_per_batch=2, points_per_shape=512,
                      lr_decoder=3e-3, lr_codes=3e-3,
                      decoder=DecoderConfig(latent_dim=8, hidden=64, n_layers=4, skip_layer=2),
                      sample=SampleConfig(n_samples=3000))
    samples = [sample_sdf(m, cfg.sample, i) for i, m in enumerate((sphere, box))]
    data = np.stack([np.concatenate([p, s[:, None]], 1) for p, s in samples])
    with torch_threads(1):
        dec, codes, log = fit_decoder(data, cfg, seed=0)
        _, codes2, log2 = fit_decoder(data, cfg, seed=0)
    assert np.array_equal(codes, codes2) and log["final_loss"] == log2["final_loss"]  # seeded
    curve = log["loss_curve"]
    assert log["steps_done"] == 300 and codes.shape == (2, 8) and len(curve) == 3
    zero = np.mean(np.abs(np.clip(data[..., 3], -0.05, 0.05)))  # loss of a zero decoder
    assert log["final_loss"] < 0.5 * zero and curve[0] > curve[1] > curve[2]
    save_model(tmp_path / "box.npz", dec, codes, [1, 2])
    back = load_model("box", tmp_path)
    x = torch.rand(100, 3) - 0.5
    z = torch.as_tensor(codes[1])
    with torch.no_grad():
        assert torch.allclose(dec(z, x), back.decoder(z, x), atol=1e-5)
    assert np.allclose(back.mean_code, codes.mean(0)) and list(back.seeds) == [1, 2]


def test_grid_mesh_is_outward_and_on_the_level_set():
    ax = np.linspace(-0.55, 0.55, 48)
    x, y, z = np.meshgrid(ax, ax, ax, indexing="ij")
    vol = (np.sqrt(x**2 + y**2 + z**2) - 0.3).astype(np.float32)
    mesh = grid_mesh(vol)
    assert mesh.volume > 0 and abs(mesh.volume / (4 / 3 * np.pi * 0.3**3) - 1) < 0.03
    assert np.abs(np.linalg.norm(mesh.vertices, axis=1) - 0.3).max() < 2e-3
    assert len(grid_mesh(np.ones((8, 8, 8), np.float32)).faces) == 0


def test_shipped_weights_have_a_manifest_and_are_small():
    folder = weights_dir()
    manifest = json.loads((folder / "manifest.json").read_text())
    total = 0
    for cat in CATEGORIES:
        entry = manifest["categories"][cat]
        for key in ("data_seeds", "n_shapes", "samples_per_shape", "steps", "final_loss",
                    "wall_seconds", "code_version", "config"):
            assert key in entry
        assert entry["data_seeds"][0] >= 10000  # training seeds, never benchmark seeds
        assert 0 < entry["final_loss"] < 0.01
        total += (folder / f"{cat}.npz").stat().st_size
    assert total < 10e6


def test_missing_weights_name_the_training_command(tmp_path):
    with pytest.raises(TactbenchError, match="tactbench baseline train touchsdf"):
        load_model("mug", tmp_path)


# --- test-time fit ---------------------------------------------------------------------------

def test_decoder_reconstructs_a_training_shape_from_dense_surface_points(mug_model):
    seed = int(mug_model.seeds[0])
    gt = world(make_shape("mug", seed))
    pts, normals = trimesh.sample.sample_surface(gt, 6000, seed=0)
    normals = gt.face_normals[normals]
    cfg = dataclasses.replace(TouchSDFConfig.profile("cpu-fast"), resolution=64)
    with torch_threads(1):
        fit = fit_code(mug_model.decoder, mug_model.mean_code, pts, normals, cfg, seed=0)
        mesh = decode_mesh(mug_model.decoder, fit.code, cfg.resolution)
    pred = trimesh.Trimesh(fit.to_world(mesh.vertices), mesh.faces)
    emd = evaluate_mesh(pred, gt).emd
    print(f"dense-fit EMD {emd:.4f}, scale {fit.scale:.4f}, offset error "
          f"{np.linalg.norm(fit.translation - OFFSET):.4f}")
    assert emd < 0.03, emd
    assert abs(fit.scale / SCALE - 1) < 0.05 and np.linalg.norm(fit.translation - OFFSET) < 0.01
    assert fit.loss < 0.5 * fit.initial_loss


def test_latent_fit_from_20_touches_beats_the_mean_code(mug_model):
    gt = world(make_shape("mug", 0))  # a benchmark object (never trained on)
    obs = TactileObservations.from_touches(touches(gt, 20), TINY.to_dict())
    cfg = dataclasses.replace(TouchSDFConfig.profile("cpu-fast"), resolution=64)
    method = TouchSDFMethod()
    mesh = method.reconstruct(obs, "a mug", 0, cfg)
    short = dataclasses.replace(cfg, iterations=30, resolution=24)
    a, b = (method.reconstruct(obs, "a mug", 1, short) for _ in range(2))
    assert np.array_equal(a.vertices, b.vertices)  # seeded, fixed threads
    t0, s0 = initial_similarity(obs.points, cfg.scale_margin)
    with torch_threads(1):
        mean = decode_mesh(mug_model.decoder, mug_model.mean_code, cfg.resolution)
    mean_world = trimesh.Trimesh(mean.vertices * s0 + t0, mean.faces)
    emd_fit, emd_mean = evaluate_mesh(mesh, gt).emd, evaluate_mesh(mean_world, gt).emd
    print(f"20-touch EMD: fitted {emd_fit:.4f}, mean code {emd_mean:.4f}")
    assert emd_fit < 0.85 * emd_mean and emd_fit < 0.06, (emd_fit, emd_mean)
    info = mesh.metadata["touchsdf"]
    assert info["category"] == "mug" and info["loss"] < info["initial_loss"]


# --- protocol ------------------------------------------------------------------------------

def test_method_follows_the_protocol_and_has_both_profiles():
    m = TouchSDFMethod()
    assert isinstance(m, Method) and m.name == "touchsdf"
    profiles = TouchSDFConfig.profiles()
    assert {"cpu-fast", "paper"} <= set(profiles)
    assert profiles["paper"].iterations > profiles["cpu-fast"].iterations
    with pytest.raises(dataclasses.FrozenInstanceError):
        profiles["cpu-fast"].iterations = 1  # type: ignore[misc]
    doc = TouchSDFConfig.__doc__ or ""
    assert all(f.name in doc for f in dataclasses.fields(TouchSDFConfig))
    doc = TrainConfig.__doc__ or ""
    assert all(f.name in doc for f in dataclasses.fields(TrainConfig))


def _weights(tmp_path, monkeypatch, names: tuple[str, ...]) -> None:
    """Point the assets at a folder holding only the shipped decoders ``names``."""
    shipped = weights_dir()
    (tmp_path / "touchsdf").mkdir()
    for name in names:
        (tmp_path / "touchsdf" / f"{name}.npz").symlink_to(shipped / f"{name}.npz")
    monkeypatch.setenv("TACTBENCH_ASSETS", str(tmp_path))


def test_category_comes_from_the_prompt_or_the_config(tmp_path, monkeypatch):
    _weights(tmp_path, monkeypatch, ("bottle", "jar", "mug", ALL_MODEL))
    assert category_of("a mug") == "mug" and category_of("Two Bottles!") == "bottle"
    assert category_of("anything", "jar") == "jar"
    assert category_of("a teapot") == ALL_MODEL  # no category of its own: the all decoder
    assert category_of("a mug or a jar") == ALL_MODEL
    assert category_of("a mug", ALL_MODEL) == ALL_MODEL
    with pytest.raises(TactbenchError, match="not a trained decoder"):
        category_of("a mug", "teapot")


def test_without_the_all_decoder_the_prompt_must_name_one_category(tmp_path, monkeypatch):
    _weights(tmp_path, monkeypatch, ("mug", "jar"))
    assert category_of("a mug") == "mug"
    with pytest.raises(TactbenchError, match="all.npz is missing"):
        category_of("a teapot")
    with pytest.raises(TactbenchError, match="not a trained decoder"):
        category_of("a mug", ALL_MODEL)


def test_an_empty_decoded_surface_falls_back_to_the_hull(mug_model):
    sphere = trimesh.creation.icosphere(3, radius=0.05)
    obs = TactileObservations.from_touches(touches(sphere, 8), TINY.to_dict())
    m = TouchSDFMethod()
    # a code far outside the training codes decodes to nothing inside the cube (or something
    # else); force "no surface" with a decoder that is positive everywhere
    dead = Decoder.from_plain_state(mug_model.decoder.config, {
        **mug_model.decoder.plain_state(),
        f"w{mug_model.decoder.config.n_layers - 1}":
            np.zeros_like(mug_model.decoder.plain_state()[
                f"w{mug_model.decoder.config.n_layers - 1}"]),
        f"b{mug_model.decoder.config.n_layers - 1}": np.ones(1, np.float32)})
    m._models["mug"] = dataclasses.replace(mug_model, decoder=dead)
    cfg = dataclasses.replace(TouchSDFConfig.profile("cpu-fast"), iterations=5, resolution=16)
    mesh = m.reconstruct(obs, "a mug", 0, cfg)
    assert mesh.is_watertight and mesh.metadata["notes"] == [
        "touchsdf decoded no surface; fell back to the convex hull"]
    with pytest.raises(ValueError, match="no surface"):
        m.reconstruct(obs, "a mug", 0, dataclasses.replace(cfg, fallback="fail"))
