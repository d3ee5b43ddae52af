"""TouchAnything records (SDFStudio layout): read them and import them into a dataset
(``ta_export`` writes ours in that layout).

A record is a folder with ``meta_data.json`` and, per touch, an RGB png, a z-depth ``.npy``, a
normal ``.npy`` and a foreground-mask png. Conventions (measured on the public sample; see
docs/dataset.md "TouchAnything records"): lengths are metres x ``scale`` (8 there);
``camtoworld`` is the OpenCV virtual camera, ``camera_offset`` behind our sensor frame; depth is
z-depth through pixel centres ``(c + 0.5, r + 0.5)``; normals point INTO the object (= -ours).
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from tactbench.dataset.records import OBJECT_ID_RE, ObjectRecord, TouchSet
from tactbench.dataset.writer import DatasetWriter
from tactbench.errors import TactbenchError
from tactbench.sensor.presets import SensorSpec, get_sensor

DEFAULT_JSON = "meta_data.json"
DEFAULT_EXPORT_SCALE = 8.0  # the public sample's (and official code's) world scale
FRAME_FILES = ("rgb_path", "mono_depth_path", "mono_normal_path", "foreground_mask")
FRAME_SUFFIXES = ("rgb.png", "depth.npy", "normal.npy", "foreground_mask.png")  # as the sample
FIX = "see docs/dataset.md 'TouchAnything records'"
SCALE_QUANTILE = 0.95  # contact depths near the undeformed gel plane (indentation ~ 0)
SCALE_WARN, SCALE_FAIL = 0.02, 0.10  # relative misfit of the rounded scale
BEHIND_GEL_WARN = 5e-4  # m: contact depth behind the gel plane that suggests a wrong scale
# A perception: TouchSet of images -> (depth (K,H,W) m, normals (K,H,W,3) sensor frame, mask).
Perceive = Callable[[TouchSet], tuple[np.ndarray, np.ndarray, np.ndarray]]


@dataclass(frozen=True, eq=False)
class TouchAnythingRecord:
    """A record converted to tactbench units and conventions.

    Attributes:
        touches: K touches; metres, sensor-frame outward normals, world = record world / scale.
        sensor: the sensor preset whose virtual camera matched the record's intrinsics.
        scale: record length units per metre (depths and translations were divided by it).
        json_path: the metadata file read.
        frames: the rgb file name of every touch (record order).
        warnings: one-line warnings (inferred scale ambiguous, empty touches, ...).
    """

    touches: TouchSet
    sensor: SensorSpec
    scale: float
    json_path: Path
    frames: tuple[str, ...]
    warnings: tuple[str, ...]


def _err(where: Path | str, problem: str, fix: str = FIX) -> TactbenchError:
    return TactbenchError(f"{where}: {problem}; {fix}")


def infer_scale(depths: np.ndarray, camera_offset: float) -> tuple[float, str | None]:
    """Record units per metre from contact z-depths (N,) in record units.

    The 95th percentile of the contact depths lies at the undeformed gel plane (indentation
    ~0), i.e. at ``scale * camera_offset``. The estimate is rounded to a whole number below 20
    (e.g. the sample's 8) and to two significant digits above (100 = cm, 1000 = mm). Returns the
    scale and a warning when the estimate misfits it by over 2 %; over 10 % raises.
    """
    d = np.asarray(depths, dtype=np.float64)[np.isfinite(depths) & (np.asarray(depths) > 0)]
    if d.size == 0:
        raise TactbenchError("the record has no contact pixels, so its length scale cannot be "
                             "inferred; pass --scale")
    est = float(np.quantile(d, SCALE_QUANTILE)) / camera_offset
    scale = float(max(1, round(est))) if est < 20 else float(f"{est:.2g}")
    misfit = abs(est / scale - 1)
    msg = (f"contact depths suggest {est:.4g} record units per metre, {100 * misfit:.1f} % from "
           f"the scale {scale:g}")
    if misfit > SCALE_FAIL:
        raise TactbenchError(f"{msg}, too far to trust; pass --scale (8 for the official "
                             f"TouchAnything records)")
    return scale, (f"{msg}; pass --scale to be sure" if misfit > SCALE_WARN else None)


def _load_meta(root: Path, json_name: str) -> tuple[dict[str, Any], Path]:
    if not root.is_dir():
        raise _err(root, "no such record folder", "pass a TouchAnything record folder")
    jpath = root / json_name
    if not jpath.is_file():
        found = sorted(p.name for p in root.glob("*.json"))
        hint = f"it has {', '.join(found[:4])}; pick one with --json" if found else FIX
        raise _err(root, f"no {json_name}", hint)
    try:
        meta = json.loads(jpath.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise _err(jpath, f"not readable JSON ({str(exc).splitlines()[0][:80]})") from None
    if not isinstance(meta, dict):
        raise _err(jpath, "the top level is not a JSON object")
    for key in ("camera_model", "height", "width", "frames"):
        if key not in meta:
            raise _err(jpath, f"lacks the key {key!r}")
    if meta["camera_model"] != "OPENCV":
        raise _err(jpath, f"camera_model is {meta['camera_model']!r}, only 'OPENCV' is "
                   "supported", "convert the record to an OpenCV pinhole camera")
    if not isinstance(meta["frames"], list) or not meta["frames"]:
        raise _err(jpath, "'frames' is not a non-empty list")
    return meta, jpath


def _matrix(value: Any, shape: tuple[int, int], where: str, jpath: Path) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise _err(jpath, f"{where} is not a numeric matrix") from None
    if arr.shape != shape or not np.isfinite(arr).all():
        raise _err(jpath, f"{where} must be a finite {shape[0]}x{shape[1]} matrix, got shape "
                   f"{arr.shape}")
    return arr


def _check_camera(frame: dict, where: str, jpath: Path, spec: SensorSpec) -> np.ndarray:
    """Validate the frame's intrinsics against ``spec``; returns its camtoworld (4,4)."""
    raw = frame["intrinsics"]
    size = 4 if isinstance(raw, list) and len(raw) == 4 else 3  # the sample's are 4x4
    k = _matrix(raw, (size, size), f"{where} intrinsics", jpath)[:3, :3]
    want = np.asarray(spec.intrinsics())
    if not np.allclose(k, want, rtol=0, atol=1e-4):
        got = f"fx={k[0, 0]:g}, fy={k[1, 1]:g}, cx={k[0, 2]:g}, cy={k[1, 2]:g}"
        raise _err(jpath, f"{where} has intrinsics {got} but the {spec.name} sensor's virtual "
                   f"camera is fx=fy={want[0, 0]:g}, cx={want[0, 2]:g}, cy={want[1, 2]:g}",
                   "pass a record of that sensor (or --sensor for another preset)")
    c2w = _matrix(frame["camtoworld"], (4, 4), f"{where} camtoworld", jpath)
    rot = c2w[:3, :3]
    if (not np.allclose(c2w[3], (0, 0, 0, 1), atol=1e-9)
            or not np.allclose(rot.T @ rot, np.eye(3), atol=1e-5) or np.linalg.det(rot) < 0):
        raise _err(jpath, f"{where} camtoworld is not a rigid transform (proper rotation, "
                   "last row 0 0 0 1)")
    return c2w


def _load_npy(path: Path, tail: tuple[int, ...], rows: int, cols: int, where: str) -> np.ndarray:
    try:
        arr = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise _err(path, f"{where}: unreadable .npy ({str(exc).splitlines()[0][:80]})") from None
    if arr.ndim == 3 and arr.shape[-1] == 1 and not tail:
        arr = arr[..., 0]
    if arr.shape != (rows, cols, *tail) or arr.dtype.kind != "f":
        raise _err(path, f"{where}: expected float array of shape {(rows, cols, *tail)}, got "
                   f"{arr.dtype} {arr.shape}")
    return arr.astype(np.float64)


def _load_png(path: Path, rows: int, cols: int, where: str) -> np.ndarray:
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise _err(path, f"{where}: not a readable image")
    if img.shape[:2] != (rows, cols) or img.dtype not in (np.uint8, np.uint16):
        raise _err(path, f"{where}: image is {img.dtype} {img.shape[1]}x{img.shape[0]}, "
                   f"expected 8 or 16 bits {cols}x{rows}")
    img = (img >> 8).astype(np.uint8) if img.dtype == np.uint16 else img
    return img if img.ndim == 3 else img[..., None]


def _load_frame(root: Path, jpath: Path, i: int, frame: Any, spec: SensorSpec,
                images_only: bool) -> tuple:
    """(c2w (4,4), depth (H,W), normal (H,W,3), foreground (H,W) bool, rgb (H,W,3) uint8);
    with ``images_only`` the depth, normal and mask are None (a perception will make them)."""
    if not isinstance(frame, dict):
        raise _err(jpath, f"frame {i} is not a JSON object")
    where = f"frame {i} ({frame.get('rgb_path', '?')})"
    needed = ("rgb_path",) if images_only else FRAME_FILES
    perceive = "give --perception unet (with --no-contact) to perceive it from the image"
    for key in (*needed, "intrinsics", "camtoworld"):
        if key not in frame:
            raise _err(jpath, f"{where} lacks the key {key!r}",
                       perceive if key in FRAME_FILES[1:] else FIX)
    paths = {key: root / str(frame[key]) for key in needed}
    for key, p in paths.items():
        if not p.is_file():
            raise _err(jpath, f"{where}: its {key} file {p.name} is missing",
                       f"restore it, or {perceive}" if key != "rgb_path"
                       else "restore it or remove the frame")
    c2w = _check_camera(frame, where, jpath, spec)
    rows, cols = spec.rows, spec.cols
    rgb = _load_png(paths["rgb_path"], rows, cols, where)
    rgb = np.ascontiguousarray(np.repeat(rgb[..., :1], 3, -1) if rgb.shape[-1] < 3
                               else rgb[..., 2::-1])  # BGR->RGB
    if images_only:
        return c2w, None, None, None, rgb
    depth = _load_npy(paths["mono_depth_path"], (), rows, cols, where)
    normal = _load_npy(paths["mono_normal_path"], (3,), rows, cols, where)
    mask = _load_png(paths["foreground_mask"], rows, cols, where)[..., 0]
    fg = mask > 0 if mask.max() <= 1 else mask >= 128
    if not (np.isfinite(depth[fg]).all() and np.isfinite(normal[fg]).all()):
        raise _err(paths["mono_depth_path"], f"{where}: NaN or infinite depth/normal inside the "
                   "foreground mask", "fix the perception output or the mask")
    return c2w, depth, normal, fg, rgb


def image_touches(rgb: np.ndarray, no_contact: np.ndarray) -> TouchSet:
    """A TouchSet of images alone (no geometry): what a perception is handed."""
    k, rows, cols = rgb.shape[:3]
    zeros = np.zeros((k, rows, cols), np.float32)
    return TouchSet(rgb=rgb, height=zeros, gel=zeros, depth=zeros,
                    normal=np.zeros((k, rows, cols, 3), np.float32), mask=zeros > 0,
                    pose=np.tile(np.eye(4), (k, 1, 1)), press_depth=np.zeros(k, np.float32),
                    contact_area=np.zeros(k, np.float32), contact_point=np.zeros((k, 3)),
                    no_contact=no_contact)


def read_record(
    path: str | os.PathLike, scale: float | None = None, json_name: str = DEFAULT_JSON,
    sensor: str = "gelsight-mini", perceive: Perceive | None = None,
    no_contact: np.ndarray | None = None,
) -> TouchAnythingRecord:
    """Read a TouchAnything record folder and convert it to tactbench units and conventions.

    ``scale`` is record units per metre; None uses the ``tactbench.scale`` key of records that
    ``ta_export.export_record`` wrote, else :func:`infer_scale` (8, the official records'
    scale, when the depth comes from ``perceive``). ``perceive`` (a TouchSet of images ->
    camera-view depth in metres, sensor-frame outward normals, mask) replaces the record's
    depth, normal and mask files, which may then be absent; it needs the sensor's
    ``no_contact`` frame. Bad input
    raises a one-line TactbenchError (missing files or keys, wrong shapes, NaN, non-OPENCV
    camera, intrinsics that are not ``sensor``'s virtual camera).
    """
    root = Path(path)
    spec = get_sensor(sensor)
    meta, jpath = _load_meta(root, json_name)
    if (meta["height"], meta["width"]) != (spec.rows, spec.cols):
        raise _err(jpath, f"images are {meta['width']}x{meta['height']} but the {spec.name} "
                   f"sensor is {spec.cols}x{spec.rows}", "pass a record of that sensor")
    if perceive is not None and no_contact is None:
        raise TactbenchError("a perception needs the sensor's no-contact frame; pass "
                             "--no-contact IMAGE (the sensor's image with nothing touching it)")
    frames = [_load_frame(root, jpath, i, fr, spec, perceive is not None)
              for i, fr in enumerate(meta["frames"])]
    c2w, depth, normal, fg, rgb = (np.stack(a) if a[0] is not None else None
                                   for a in zip(*frames, strict=True))
    warns: list[str] = []
    if perceive is not None:
        scale = _perceived_scale(scale, meta, warns)
        depth_m, normal_s, fg = perceive(touches=image_touches(rgb, no_contact))
        depth, normal = depth_m * scale, -normal_s  # back to the record's units and sign
    mask = fg & (depth > 0)
    if (fg & ~mask).any():
        warns.append(f"{int((fg & ~mask).sum())} foreground pixels without a positive depth "
                     "were left out of the contact masks")
    ours = meta.get("tactbench")
    if scale is None and isinstance(ours, dict) and isinstance(ours.get("scale"), (int, float)):
        scale = ours["scale"]  # written by export_record
    if scale is None:
        scale, warn = infer_scale(depth[mask], spec.camera_offset)
        warns.extend([warn] if warn else [])
    scale = float(scale)
    if not (np.isfinite(scale) and scale > 0):
        raise TactbenchError(f"--scale {scale} must be a positive number of record units per "
                             "metre (8 for the official records)")
    touches = _convert(c2w, depth, normal, mask, rgb, spec, scale, jpath, warns)
    if no_contact is not None:
        touches = replace(touches, no_contact=no_contact)
    names = tuple(str(fr["rgb_path"]) for fr in meta["frames"])
    return TouchAnythingRecord(touches, spec, scale, jpath.resolve(), names, tuple(warns))


def _perceived_scale(scale: float | None, meta: dict, warns: list[str]) -> float:
    """The record scale when its depths are perceived (they cannot reveal it)."""
    ours = meta.get("tactbench")
    if scale is None and isinstance(ours, dict) and isinstance(ours.get("scale"), (int, float)):
        return float(ours["scale"])
    if scale is None:
        warns.append(f"no --scale given; assumed {DEFAULT_EXPORT_SCALE:g} record units per metre "
                     "(the official records')")
        return DEFAULT_EXPORT_SCALE
    return float(scale)


def _convert(c2w: np.ndarray, depth: np.ndarray, normal: np.ndarray, mask: np.ndarray,
             rgb: np.ndarray, spec: SensorSpec, scale: float, jpath: Path,
             warns: list[str]) -> TouchSet:
    """Record arrays (record units, inward normals) -> TouchSet (metres, outward normals)."""
    off = spec.camera_offset
    depth_m = np.where(mask, depth / scale, 0.0).astype(np.float32)
    n = -normal
    norm = np.linalg.norm(n, axis=-1)
    med = float(np.median(norm[mask])) if mask.any() else 1.0
    if mask.any() and (not 0.9 <= med <= 1.1 or norm[mask].min() < 1e-6):
        raise _err(jpath, f"contact normals are not unit vectors (median length {med:.3g})",
                   "store them as unit vectors in [-1, 1], not encoded as (n + 1) / 2")
    n = np.where(mask[..., None], n / np.where(mask, norm, 1.0)[..., None], 0.0)
    if mask.any() and np.median(n[mask][:, 2]) > 0:
        warns.append("the normals point away from the camera after conversion; TouchAnything "
                     "records store them pointing into the object (z > 0)")
    behind = float((depth_m.max() - off) * (mask.any()))
    if behind > BEHIND_GEL_WARN:
        warns.append(f"contact depths reach {1e3 * behind:.2f} mm behind the gel plane; check "
                     "the scale (their indentation is clipped to 0)")
    height = np.where(mask, np.clip(off - depth_m, 0, None), 0).astype(np.float32)
    cam_t_sensor = np.eye(4)
    cam_t_sensor[2, 3] = off
    world_t_cam = c2w.copy()
    world_t_cam[:, :3, 3] /= scale
    pose = world_t_cam @ cam_t_sensor
    points = np.empty((len(mask), 3))
    for k in range(len(mask)):
        rows, cols = np.nonzero(mask[k])
        if rows.size == 0:
            warns.append(f"touch {k} has no contact pixels; its contact point is the sensor "
                         "origin")
            points[k] = pose[k, :3, 3]
            continue
        i = np.argmin((rows - rows.mean()) ** 2 + (cols - cols.mean()) ** 2)
        r, c, d = rows[i], cols[i], float(depth_m[k, rows[i], cols[i]])
        p = np.array([(c + 0.5 - spec.cols / 2) * d / spec.focal,
                      (r + 0.5 - spec.rows / 2) * d / spec.focal, d, 1.0])
        points[k] = (world_t_cam[k] @ p)[:3]
    return TouchSet(
        rgb=rgb, height=height, gel=height, depth=depth_m, normal=n.astype(np.float32),
        mask=mask, pose=pose, press_depth=height.reshape(len(mask), -1).max(axis=1),
        contact_area=(mask.reshape(len(mask), -1).sum(axis=1) * spec.pixel_size ** 2),
        contact_point=points,
    )


def import_record(path: str | os.PathLike, out: str | os.PathLike, object_id: str | None = None,
                  category: str = "unknown", prompt: str = "an object",
                  scale: float | None = None, json_name: str = DEFAULT_JSON,
                  sensor: str = "gelsight-mini", perceive: Perceive | None = None,
                  no_contact: np.ndarray | None = None) -> ObjectRecord:
    """Write a record as one object of the tactbench dataset ``out`` (added if ``out`` exists).

    The object has no ground-truth mesh (0 vertices and faces) and ``scale`` 1 (its normalised
    frame is the world frame: record world / record scale, metres). Returns the ObjectRecord.
    """
    rec = read_record(path, scale=scale, json_name=json_name, sensor=sensor, perceive=perceive,
                      no_contact=no_contact)
    oid = object_id
    if oid is None:  # the folder name, made a valid id
        name = re.sub(r"[^A-Za-z0-9_.+-]", "_", Path(path).resolve().name)
        oid = name[:200].lstrip(".+-") or "record"
    if not OBJECT_ID_RE.match(oid):
        raise TactbenchError(f"object id {oid!r} is not valid; use letters, digits and _ . + - "
                             "(at most 200 characters)")
    record = ObjectRecord(
        object_id=oid, category=str(category), prompt=str(prompt),
        source=f"touchanything:{rec.json_path} (scale {rec.scale:g} units/m)", seed=None,
        scale=1.0, vertices=np.zeros((0, 3)), faces=np.zeros((0, 3), dtype=np.int32),
        touches=rec.touches, warnings=rec.warnings,
    )
    attrs = {"sensor": rec.sensor.to_dict(), "source_format": "touchanything-record"}
    with DatasetWriter(out, attrs) as writer:
        writer.write(record)
    return record
