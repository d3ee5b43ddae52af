"""Export a dataset object as a TouchAnything record (SDFStudio layout), for the official GPU
code; the conventions are those ``ta_record`` reads (docs/dataset.md "TouchAnything records")."""

from __future__ import annotations

import json
import os
import secrets
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from tactbench.dataset._fs import fsync_dir, fsync_file
from tactbench.dataset.reader import open_dataset
from tactbench.dataset.ta_record import (
    DEFAULT_EXPORT_SCALE,
    DEFAULT_JSON,
    FRAME_FILES,
    FRAME_SUFFIXES,
)
from tactbench.errors import TactbenchError
from tactbench.sensor.presets import SensorSpec


def export_record(dataset_path: str | os.PathLike, object_id: str, out_dir: str | os.PathLike,
                  scale: float = DEFAULT_EXPORT_SCALE, touches: int | None = None) -> Path:
    """Write an object's (first ``touches``) touches as a TouchAnything record folder.

    Record world = tactbench world x ``scale``. The folder appears complete or not at all (it is
    written as a hidden sibling and renamed); it must not exist or be empty. Returns it.
    """
    import cv2

    if not (isinstance(scale, (int, float, np.floating)) and np.isfinite(scale) and scale > 0):
        raise TactbenchError(f"--scale {scale} must be a positive number of record units per "
                             "metre (8 for the official code)")
    with open_dataset(dataset_path) as ds:
        rec = ds.read(object_id, touches=touches)
        try:
            spec = SensorSpec(**{k: ds.sensor[k] for k in SensorSpec.__dataclass_fields__})
        except (KeyError, TypeError):
            raise TactbenchError(f"{dataset_path} has no usable sensor description; regenerate "
                                 "it with `tactbench generate`") from None
    t = rec.touches
    if len(t) == 0 or not np.isfinite(t.pose).all():
        raise TactbenchError(f"object {object_id!r} has no touches (or non-finite poses) to "
                             "export; ask for --touches 1 or more, or regenerate it")
    out = Path(out_dir)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise TactbenchError(f"{out} already exists and is not an empty folder; pass a new "
                             "folder or delete it")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f".{out.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
    fg = t.depth > 0
    sensor_t_cam = np.eye(4)
    sensor_t_cam[2, 3] = -spec.camera_offset
    c2w = t.pose @ sensor_t_cam
    c2w[:, :3, 3] *= scale
    f, cx, cy = spec.focal, spec.cols / 2, spec.rows / 2
    intr = [[f, 0.0, cx, 0.0], [0.0, f, cy, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
    frames, pts = [], [c2w[:, :3, 3]]
    try:
        tmp.mkdir()
        for k in range(len(t)):
            names = {key: f"{k:06d}_{sfx}" for key, sfx in zip(FRAME_FILES, FRAME_SUFFIXES,
                                                                 strict=True)}
            depth = np.where(fg[k], t.depth[k].astype(np.float64) * scale, 0.0)
            normal = np.where(fg[k][..., None], -t.normal[k], np.float32([0, 0, 1]))
            mask = np.repeat((fg[k] * 255).astype(np.uint8)[..., None], 3, axis=-1)
            if not (cv2.imwrite(str(tmp / names["rgb_path"]), t.rgb[k][..., ::-1])
                    and cv2.imwrite(str(tmp / names["foreground_mask"]), mask)):
                raise TactbenchError(f"cannot write PNGs into {tmp.parent}; pick another folder")
            np.save(tmp / names["mono_depth_path"], depth)
            np.save(tmp / names["mono_normal_path"], normal.astype(np.float32))
            frames.append({**names, "camtoworld": c2w[k].tolist(), "intrinsics": intr})
            r, c = np.nonzero(fg[k])
            cam = np.stack([(c + 0.5 - cx) / f, (r + 0.5 - cy) / f, np.ones(len(r))], axis=1)
            cam *= depth[r, c, None]
            pts.append(cam @ c2w[k, :3, :3].T + c2w[k, :3, 3])
        meta = _meta(frames, np.concatenate(pts), t.depth[fg] * scale, spec, scale,
                     dataset_path, object_id)
        (tmp / DEFAULT_JSON).write_text(json.dumps(meta, indent=2), encoding="utf-8")
        for p in tmp.iterdir():
            fsync_file(p)
        fsync_dir(tmp)
        if out.is_dir():
            out.rmdir()
        os.rename(tmp, out)
        fsync_dir(out.parent)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def _meta(frames: list[dict], points: np.ndarray, depths: np.ndarray, spec: SensorSpec,
          scale: float, dataset_path: Any, object_id: str) -> dict[str, Any]:
    """The metadata JSON: sample keys, a scene box around cameras and contacts, provenance."""
    pad = 0.05 * float(np.linalg.norm(np.ptp(points, axis=0)))
    lo, hi = points.min(axis=0) - pad, points.max(axis=0) + pad
    d_lo, d_hi = (depths.min(), depths.max()) if depths.size else (spec.camera_offset * scale,) * 2
    return {
        "camera_model": "OPENCV", "height": spec.rows, "width": spec.cols,
        "has_mono_prior": True, "has_foreground_mask": True, "worldtogt": np.eye(4).tolist(),
        "scene_box": {"aabb": [lo.tolist(), hi.tolist()], "near": 0.5 * float(d_lo),
                      "far": 2.0 * float(d_hi), "radius": 0.5 * float(np.linalg.norm(hi - lo)),
                      "collider_type": "near_far"},
        "frames": frames,
        "tactbench": {"scale": float(scale), "dataset": str(dataset_path),
                      "object_id": object_id, "sensor": spec.to_dict(),
                      "world": "tactbench world frame (metres) x scale"},
    }
