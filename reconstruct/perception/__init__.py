"""Perception: tactile images -> depth, normals and contact mask (``--perception``).

``oracle`` hands a method the simulator's exact maps; ``unet`` (the multi-head U-Net) and
``mlp-poisson`` (per-pixel gradient MLP + Poisson integration) see only the images and the
no-contact frame. Weights per sensor ship in ``assets/perception/<sensor>-<kind>.pt``;
``unet:PATH`` or ``mlp-poisson:PATH`` names a user's own file.
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

import numpy as np
import torch

from reconstruct.perception.base import GelGeometry, Perception
from reconstruct.perception.camera import camera_view
from reconstruct.perception.integer_unet import IntegerUNet
from reconstruct.perception.mlp_poisson import IntegerMLP, MLPPoisson, MLPPoissonConfig
from reconstruct.perception.unet import UNetConfig
from reconstruct.perception.unet_perception import UNetPerception
from reconstruct.virtual_camera import VirtualCamera
from tactbench.assets import assets_dir
from tactbench.dataset import TouchSet
from tactbench.errors import TactbenchError

KINDS = ("oracle", "unet", "mlp-poisson")
# Bump when the code that turns network output into geometry changes: results keyed on an older
# fingerprint are then computed again.
VERSION = 4  # 4: integer programs (exact float32 sums), mlp-poisson on 2x2 blocks; 3: float64

__all__ = ["KINDS", "GelGeometry", "Perception", "fingerprint", "load_perception",
           "perceive_camera", "perceive_touches", "split_name", "weights_path"]


def split_name(name: str) -> tuple[str, str | None]:
    """("unet", None) for "unet"; ("unet", PATH) for "unet:PATH"; checks the kind."""
    kind, _, path = str(name).partition(":")
    if kind not in KINDS:
        raise TactbenchError(f"unknown perception {name!r}; choose one of: {', '.join(KINDS)} "
                             "(or unet:PATH / mlp-poisson:PATH for your own weights)")
    if kind == "oracle" and path:
        raise TactbenchError("the oracle perception takes no weights; use --perception oracle")
    return kind, path or None


def weights_path(kind: str, sensor_name: str) -> Path:
    """The shipped weights of ``kind`` for a sensor preset."""
    return assets_dir() / "perception" / f"{sensor_name}-{kind}.pt"


@functools.lru_cache(maxsize=8)
def _load(kind: str, path: str, stamp: tuple[int, int], sensor: str, rows: int, cols: int,
          pixel_size: float) -> Perception:
    """The perception in ``path``; ``stamp`` (mtime, size) makes a rewritten file load anew."""
    try:
        saved = torch.load(path, weights_only=True)
    except FileNotFoundError:
        raise TactbenchError(f"no {kind} weights for sensor {sensor} at {path}; train them with "
                             f"`tactbench perception train --kind {kind} --sensor {sensor}` or "
                             "use --perception oracle") from None
    except Exception as exc:  # a damaged or foreign file
        raise TactbenchError(f"{path} is not a perception weights file ({exc}); retrain it "
                             "with `tactbench perception train`") from None
    if saved.get("kind") != kind:
        raise TactbenchError(f"{path} holds {saved.get('kind')} weights, not {kind}")
    if saved.get("sensor") != sensor:
        raise TactbenchError(f"{path} was trained for sensor {saved.get('sensor')}, the data is "
                             f"of {sensor}; train one with `tactbench perception train --sensor "
                             f"{sensor}`")
    if "program" not in saved:
        raise TactbenchError(f"{path} holds {kind} weights of an older tactbench (no integer "
                             "program); retrain them with `tactbench perception train`")
    if kind == "unet":
        program = IntegerUNet.from_dict(UNetConfig.from_dict(saved["net"]), saved["program"])
        perception = UNetPerception(program, float(saved.get("mask_logit", 0.0)))
    else:
        perception = MLPPoisson(IntegerMLP.from_dict(saved["program"]),
                                MLPPoissonConfig(**saved["config"]), pixel_size)
    if (perception.rows, perception.cols) != (rows, cols):
        raise TactbenchError(f"{path} was made for {perception.rows}x{perception.cols} "
                             f"images, the sensor's are {rows}x{cols}")
    return perception


def _where(kind: str, path: str | None, sensor: dict) -> str:
    return path or str(weights_path(kind, str(sensor.get("name"))))


def fingerprint(name: str, sensor: dict) -> str:
    """What the results of perception ``name`` depend on: its kind, the digest of its weights
    file and VERSION (``oracle`` for the oracle); part of every evaluation's result key."""
    kind, path = split_name(name)
    if kind == "oracle":
        return "oracle"
    where = Path(_where(kind, path, sensor))
    try:
        digest = hashlib.sha256(where.read_bytes()).hexdigest()[:16]
    except OSError:
        digest = "missing"
    return f"{kind}:{digest}:v{VERSION}"


def load_perception(name: str, sensor: dict) -> Perception:
    """The learned perception ``name`` ("unet", "mlp-poisson" or "<kind>:PATH") of a sensor."""
    kind, path = split_name(name)
    if kind == "oracle":
        raise TactbenchError("the oracle is not a learned perception; it reads the dataset")
    cam = VirtualCamera.from_sensor(sensor)
    where = _where(kind, path, sensor)
    try:
        stat = Path(where).stat()
        stamp = (stat.st_mtime_ns, stat.st_size)
    except OSError:
        stamp = (0, 0)
    return _load(kind, where, stamp, str(sensor.get("name")), cam.rows, cam.cols,
                 cam.pixel_size)


def perceive_camera(name: str, rgb: np.ndarray, no_contact: np.ndarray | None,
                    sensor: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, GelGeometry]:
    """Depth (K, H, W), sensor-frame normals (K, H, W, 3) and mask (K, H, W) per camera pixel
    from images alone, and the gel-grid geometry they came from."""
    perception = load_perception(name, sensor)
    geo = perception(rgb, no_contact)
    cam = VirtualCamera.from_sensor(sensor)
    views = [camera_view(h, m, n, cam) for h, m, n in zip(geo.height, geo.mask, geo.normal,
                                                         strict=True)]
    if not views:
        empty = np.zeros((0, cam.rows, cam.cols), np.float32)
        return empty, np.zeros((*empty.shape, 3), np.float32), empty > 0, geo
    depth, normal, mask = (np.stack(v) for v in zip(*views, strict=True))
    return depth, normal, mask, geo


def perceive_touches(name: str, touches: TouchSet, sensor: dict
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ``tactbench.perception`` entry point: camera-view depth (K, H, W), sensor-frame
    normals (K, H, W, 3) and mask (K, H, W) of ``touches`` as perception ``name`` sees them
    (``oracle``: the dataset's own maps). Raises TactbenchError for an unknown name, missing
    weights or a dataset without no-contact frames."""
    kind, _ = split_name(name)
    if kind == "oracle":
        return touches.depth, touches.normal, touches.depth > 0
    depth, normal, mask, _ = perceive_camera(name, touches.rgb, touches.no_contact, sensor)
    return depth, normal, mask
