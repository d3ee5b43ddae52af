"""TouchAnything records: units/conventions of the real sample, export/import round trip, errors."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.ndimage import binary_erosion, gaussian_filter

from tactbench.cli import main
from tactbench.dataset import open_dataset
from tactbench.dataset.ta_export import export_record
from tactbench.dataset.ta_record import import_record, infer_scale, read_record
from tactbench.errors import TactbenchError

SAMPLE = Path(__file__).parents[2] / ".." / "shared" / "data" / "touchanything_sample"
needs_sample = pytest.mark.skipif(not (SAMPLE / "meta_data.json").is_file(),
                                  reason="shared TouchAnything sample not available")
OFFSET, FOCAL = 0.02, 320.0


def _smooth(values: np.ndarray, mask: np.ndarray, sigma: float = 2.0) -> np.ndarray:
    """Mask-normalised Gaussian smoothing of (H,W) or (H,W,C) values (the sample is noisy)."""
    weight = np.maximum(gaussian_filter(mask.astype(np.float64), sigma), 1e-9)
    if values.ndim == 2:
        return gaussian_filter(np.where(mask, values, 0).astype(np.float64), sigma) / weight
    return np.stack([_smooth(values[..., i], mask, sigma) for i in range(values.shape[-1])], -1)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-30)


def _gradient_normals(depth: np.ndarray, unit_rays: bool = False) -> np.ndarray:
    """Outward sensor-frame normals (H,W,3) of the surface back-projected from a depth map.

    ``unit_rays`` reads the depth as distance along the ray instead of z-depth.
    """
    ds = _smooth(depth, depth > 0)
    rows, cols = depth.shape
    uu, vv = np.meshgrid((np.arange(cols) + 0.5 - cols / 2) / FOCAL,
                         (np.arange(rows) + 0.5 - rows / 2) / FOCAL)
    rays = np.stack([uu, vv, np.ones_like(uu)], axis=-1)
    if unit_rays:
        rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
    pts = rays * ds[..., None]
    return _unit(-np.cross(np.gradient(pts, axis=1), np.gradient(pts, axis=0)))  # to camera


def _angles(touches, unit_rays: bool = False) -> np.ndarray:
    """Angles (deg) between the (smoothed) normals and depth-gradient normals in the masks."""
    out = []
    for k in range(len(touches)):
        inner = binary_erosion(touches.mask[k], iterations=6)
        g = _gradient_normals(touches.depth[k], unit_rays)[inner]
        n = _unit(_smooth(touches.normal[k], touches.mask[k]))[inner]
        cos = np.clip((g * n).sum(-1), -1, 1)
        out.append(np.degrees(np.arccos(cos)))
    return np.concatenate(out)


@pytest.fixture(scope="module")
def sample():
    if not (SAMPLE / "meta_data.json").is_file():
        pytest.skip("shared TouchAnything sample not available")
    return read_record(SAMPLE)


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    """A mug with 3 touches simulated by the real pipeline."""
    from tactbench.pipeline import GenerateConfig, generate
    from tactbench.shapes import resolve_shapes

    base = GenerateConfig()
    out = tmp_path_factory.mktemp("sim") / "mug.h5"
    generate(resolve_shapes("mug", per_category=1),
             replace(base, contact=replace(base.contact, touches=3)), out, show_progress=False)
    return out


@pytest.fixture()
def exported(sim, tmp_path):
    return export_record(sim, "mug-0000", tmp_path / "rec")


# ---- the real sample -------------------------------------------------------------------------

def test_sample_units(sample):
    t = sample.touches
    assert sample.scale == 8.0 and sample.warnings == ()
    assert len(t) == 20 and t.image_shape == (240, 320)
    d = t.depth[t.mask]
    # the record's z-depths (0.146-0.161) / 8: the gel plane at 2 cm, indentations 0-1.7 mm
    assert 0.0195 < np.median(d) < 0.02
    assert d.min() > OFFSET - 2e-3 and d.max() < OFFSET + 2e-4
    assert (t.depth[~t.mask] == 0).all() and t.mask.sum() == 301_107  # the PNG masks
    assert 0 <= t.height.min() and t.height.max() < 2e-3
    np.testing.assert_allclose(t.height[t.mask], np.clip(OFFSET - d, 0, None), atol=1e-9)
    np.testing.assert_allclose(t.press_depth, t.height.reshape(20, -1).max(1))
    np.testing.assert_allclose(t.contact_area, t.mask.sum((1, 2)) * 62.5e-6 ** 2, rtol=1e-6)


def test_sample_normals_and_conventions(sample):
    t = sample.touches
    n = t.normal[t.mask]
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1, atol=1e-6)
    assert np.median(n[:, 2]) < -0.9  # outward: facing the camera
    assert (t.normal[~t.mask] == 0).all()
    # normals agree with the back-projected z-depth, both smoothed with sigma 2 px (measured:
    # median 3.9 deg, p90 10.0 deg); reading the depth as ray distance fits far worse (14.5 deg)
    z_depth, ray = _angles(t), _angles(t, unit_rays=True)
    assert np.median(z_depth) < 5.0 and np.quantile(z_depth, 0.9) < 12.0
    assert np.median(ray) > 2.5 * np.median(z_depth)


def test_sample_poses_and_contact_points(sample):
    t = sample.touches
    rot = t.pose[:, :3, :3]
    np.testing.assert_allclose(np.linalg.det(rot), 1, atol=1e-9)
    np.testing.assert_allclose(rot.transpose(0, 2, 1) @ rot, np.broadcast_to(np.eye(3), rot.shape),
                               atol=1e-9)
    cp = t.contact_point
    spread = np.linalg.norm(cp[:, None] - cp[None], axis=-1).max()
    assert 0.05 < spread < 0.2  # measured 0.155 m: an object ~20 cm across
    # contact points lie in front of their sensors: sensor-frame z = -indentation
    local = np.einsum("kji,kj->ki", rot, cp - t.pose[:, :3, 3])
    # (up to 0.15 mm behind the gel plane: perception noise)
    assert np.all(local[:, 2] < 2e-4) and np.all(local[:, 2] > -2e-3)
    # OpenCV camtoworld: world normals point away from the object (measured 94 %)
    k, r, c = np.nonzero(t.mask)
    p_cam = np.stack([(c + 0.5 - 160) / FOCAL, (r + 0.5 - 120) / FOCAL, np.ones_like(c, float)],
                     1) * t.depth[k, r, c, None]
    p_world = np.einsum("nij,nj->ni", rot[k], p_cam - [0, 0, OFFSET]) + t.pose[k, :3, 3]
    n_world = np.einsum("nij,nj->ni", rot[k], t.normal[k, r, c])
    centre = (p_world.min(0) + p_world.max(0)) / 2
    assert ((n_world * (p_world - centre)).sum(1) > 0).mean() > 0.9


@needs_sample
def test_import_sample_and_summary(sample, tmp_path):
    out = tmp_path / "ta.h5"
    assert main(["import-record", str(SAMPLE), "--out", str(out), "--category", "camera",
                 "--prompt", "a camera"]) == 0
    with open_dataset(out) as ds:
        (row,) = ds.summary()
        rec = ds.read(ds.object_ids[0])
    assert row["object_id"] == "touchanything_sample" and row["n_touches"] == 20
    assert row["n_vertices"] == row["n_faces"] == 0 and row["category"] == "camera"
    assert len(rec.mesh_world().vertices) == 0 and rec.prompt == "a camera"
    for f in ("depth", "normal", "mask", "pose", "contact_point", "rgb"):
        np.testing.assert_array_equal(getattr(rec.touches, f), getattr(sample.touches, f))


def test_infer_scale():
    d = np.linspace(OFFSET - 1e-3, OFFSET, 1000)
    assert infer_scale(d * 8, OFFSET) == (8.0, None)
    assert infer_scale(d, OFFSET) == (1.0, None)
    assert infer_scale(d * 1000, OFFSET)[0] == 1000.0
    scale, warn = infer_scale(d * 8.3, OFFSET)
    assert scale == 8.0 and "pass --scale" in warn
    assert "6.0 %" in infer_scale(d * 8.5, OFFSET)[1]  # halfway between 8 and 9
    with pytest.raises(TactbenchError, match="pass --scale"):
        infer_scale(d * 1.3, OFFSET)
    with pytest.raises(TactbenchError, match="no contact pixels"):
        infer_scale(np.zeros(3), OFFSET)


# ---- our simulated touches: export -> import -------------------------------------------------

def test_export_format(exported):
    meta = json.loads((exported / "meta_data.json").read_text())
    assert meta["camera_model"] == "OPENCV" and (meta["height"], meta["width"]) == (240, 320)
    assert meta["has_mono_prior"] and meta["has_foreground_mask"] and len(meta["frames"]) == 3
    fr = meta["frames"][1]
    assert fr["rgb_path"] == "000001_rgb.png" and np.array(fr["intrinsics"]).shape == (4, 4)
    depth = np.load(exported / fr["mono_depth_path"])
    normal = np.load(exported / fr["mono_normal_path"])
    assert depth.dtype == np.float64 and normal.dtype == np.float32
    import cv2

    mask = cv2.imread(str(exported / fr["foreground_mask"]), cv2.IMREAD_UNCHANGED)
    assert mask.shape == (240, 320, 3) and set(np.unique(mask)) == {0, 255}
    fg = mask[..., 0] > 0
    assert ((depth > 0) == fg).all() and 0.15 < np.median(depth[fg]) < 0.16  # x 8
    assert np.median(normal[fg][:, 2]) > 0.9  # theirs point into the object
    np.testing.assert_array_equal(normal[~fg], np.broadcast_to([0, 0, 1], normal[~fg].shape))
    assert not list(exported.parent.glob(".*tmp"))


@pytest.mark.parametrize("infer", [False, True])
def test_round_trip(sim, exported, infer):
    if infer:  # drop our provenance key so the scale is inferred from the depths
        meta_path = exported / "meta_data.json"
        meta = json.loads(meta_path.read_text())
        del meta["tactbench"]
        meta_path.write_text(json.dumps(meta))
    back = read_record(exported)
    assert back.scale == 8.0 and back.warnings == ()
    with open_dataset(sim) as ds:
        a = ds.read("mug-0000").touches
    b = back.touches
    np.testing.assert_allclose(b.depth, a.depth, rtol=0, atol=1e-6)
    np.testing.assert_allclose(b.normal, a.normal, rtol=0, atol=1e-6)
    np.testing.assert_allclose(b.pose, a.pose, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(b.mask, a.depth > 0)  # the camera's view of the contact
    assert (a.mask & ~b.mask).sum() == 0 and (b.mask & ~a.mask).sum() < 0.005 * a.mask.sum()
    np.testing.assert_array_equal(b.rgb, a.rgb)
    # derived fields: perspective vs orthographic indentation (measured < 0.09 mm), contact
    # point of the mask centroid vs the simulator's (measured < 0.7 mm)
    assert np.abs(b.height - a.height)[a.mask].max() < 1.5e-4
    assert np.linalg.norm(b.contact_point - a.contact_point, axis=1).max() < 2e-3
    # the simulator's normals fit its depth maps far better than the real sample's (< 1 deg)
    assert np.median(_angles(b)) < 1.0


def test_cli_export_import(sim, tmp_path):
    rec = tmp_path / "rec"
    assert main(["export-record", str(sim), "--object", "mug-0000", str(rec),
                 "--touches", "2", "--scale", "4"]) == 0
    assert len(json.loads((rec / "meta_data.json").read_text())["frames"]) == 2
    out = tmp_path / "back.h5"
    assert main(["import-record", str(rec), "--out", str(out), "--object", "mug-back"]) == 0
    with open_dataset(out) as ds:
        b = ds.read("mug-back").touches
    with open_dataset(sim) as ds:
        a = ds.read("mug-0000", touches=2).touches
    np.testing.assert_allclose(b.pose, a.pose, atol=1e-9)
    np.testing.assert_allclose(b.depth, a.depth, atol=1e-6)


def test_export_is_atomic(sim, tmp_path, monkeypatch):
    full = tmp_path / "full"
    (full / "x").mkdir(parents=True)
    with pytest.raises(TactbenchError, match="not an empty folder"):
        export_record(sim, "mug-0000", full)
    calls = []

    def boom(*args, **kwargs):
        calls.append(args)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real_save(*args, **kwargs)

    real_save = np.save
    monkeypatch.setattr(np, "save", boom)
    with pytest.raises(KeyboardInterrupt):
        export_record(sim, "mug-0000", tmp_path / "rec")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["full"]


# ---- bad input -------------------------------------------------------------------------------

def _edit(rec: Path, fn) -> None:
    path = rec / "meta_data.json"
    meta = json.loads(path.read_text())
    fn(meta)
    path.write_text(json.dumps(meta))


def _one_line_error(match: str, *args, **kwargs) -> str:
    with pytest.raises(TactbenchError, match=match) as info:
        read_record(*args, **kwargs)
    assert "\n" not in str(info.value)
    return str(info.value)


def test_bad_records(exported, tmp_path):
    _one_line_error("no such record folder", tmp_path / "nope")
    _one_line_error("no other.json.*it has meta_data.json", exported, json_name="other.json")
    bad = tmp_path / "bad"
    for edit, match in [
        (lambda m: m.update(camera_model="PINHOLE"), "only 'OPENCV'"),
        (lambda m: m.pop("frames"), "lacks the key 'frames'"),
        (lambda m: m["frames"][1]["intrinsics"][0].__setitem__(0, 300.0),
         "frame 1 .*fx=300.*fx=fy=320"),
        (lambda m: m.update(width=640), "images are 640x240"),
        (lambda m: m["frames"][0]["camtoworld"][0].__setitem__(0, 2.0), "not a rigid"),
        (lambda m: m["frames"][2].pop("mono_normal_path"), "lacks the key"),
    ]:
        shutil.rmtree(bad, ignore_errors=True)
        shutil.copytree(exported, bad)
        _edit(bad, edit)
        _one_line_error(match, bad)
    shutil.rmtree(bad)
    shutil.copytree(exported, bad)
    (bad / "000001_depth.npy").unlink()
    _one_line_error("frame 1 .*000001_depth.npy is missing", bad)
    shutil.copytree(exported, bad, dirs_exist_ok=True)
    depth = np.load(bad / "000002_depth.npy")
    depth[depth > 0] = np.nan
    np.save(bad / "000002_depth.npy", depth)
    _one_line_error("NaN", bad)
    np.save(bad / "000002_depth.npy", depth[:10])
    _one_line_error(r"shape \(240, 320\)", bad)
    with pytest.raises(TactbenchError, match="--scale"):
        read_record(exported, scale=-1.0)
    with pytest.raises(TactbenchError, match="object id"):
        import_record(exported, tmp_path / "x.h5", object_id="bad id")
