"""Training of the perception U-Net on simulated touches (datasets written by tactbench).

Targets come from the datasets' oracle arrays (this is the only place learned perception sees
them): the object's indentation ``height`` (mm), the contact ``mask`` and the surface normals
brought from the camera view onto the gel grid. Losses (per pixel): 0.1 x L1(height in mm) +
1.0 x (1 - cos) of the normals on contact pixels + 5.0 x BCE(mask); AdamW, cosine schedule.
Distillation (``distil_from``, profile ``fast``): a smaller network also learns a trained
teacher's outputs on the same crops (L1 of the heights, (1 - cos) of the normals on contact
pixels, L1 of the mask logits clamped at 10), which carries the teacher's accuracy into a
network half its cost.
Each step draws ``batch`` random crops, most centred on a contact pixel; the step's crops come
from a generator seeded by (seed, step), so a resumed run draws the same crops as an
uninterrupted one. A checkpoint is written every ``checkpoint_every`` steps.
"""

from __future__ import annotations

import math
import pickle
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as F  # noqa: N812

from reconstruct.files import written_atomically
from reconstruct.perception.camera import gel_view
from reconstruct.perception.integer_unet import (
    IntegerUNet,
    input_integers,
    integer_unet,
    run_program,
)
from reconstruct.perception.unet import NETS, TactileUNet, UNetConfig, input_channels
from reconstruct.virtual_camera import VirtualCamera
from tactbench.dataset import open_dataset
from tactbench.errors import TactbenchError, named

HOLDOUT_EVERY = 10  # objects whose seed % 10 == 9 are held out for validation
MASK_LOGITS = (0.0, 0.5, 1.0, 1.5, 2.0, 2.5)  # candidate contact thresholds of the mask head
CALIBRATION = 32  # training touches whose activations set the integer program's scales


@dataclass(frozen=True)
class UNetTrainConfig:
    """Settings of :func:`train_unet`.

    Attributes:
        net: the network's shape.
        steps: optimiser steps.
        batch: crops per step.
        crop: crop edge in image pixels (even).
        lr, weight_decay: AdamW settings (cosine decay of lr to 0 over ``steps``).
        loss_height, loss_normal, loss_mask: loss weights (height in mm).
        contact_crops: fraction of crops centred on a random contact pixel (else anywhere).
        checkpoint_every: steps between checkpoints.
        seed: seed of the initial weights and of every step's crops.
        distil_from: weights file of a teacher U-Net whose outputs the network also learns
            ("": none).
        distil_height, distil_normal, distil_mask: weights of the three distances to the
            teacher (height in mm; normals on contact pixels; mask logits).
    """

    net: UNetConfig = field(default_factory=UNetConfig)
    steps: int = 3000
    batch: int = 12
    crop: int = 128
    lr: float = 1e-3
    weight_decay: float = 1e-2
    loss_height: float = 0.1
    loss_normal: float = 1.0
    loss_mask: float = 5.0
    contact_crops: float = 0.75
    checkpoint_every: int = 100
    seed: int = 0
    distil_from: str = ""
    distil_height: float = 1.0
    distil_normal: float = 10.0
    distil_mask: float = 0.1

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def profiles(cls) -> dict[str, UNetTrainConfig]:
        """``wide``: a decoder per output, trained alone (3000 steps); ``fast``: the shipped
        one-decoder network, distilled from a ``wide`` one (5000 steps, normals weighted 3x;
        set ``distil_from``)."""
        return {"wide": cls(net=NETS["wide"]),
                "fast": cls(net=NETS["fast"], steps=5000, loss_normal=3.0)}

    @classmethod
    def profile(cls, name: str) -> UNetTrainConfig:
        """The profile called ``name`` (TactbenchError names the known ones)."""
        return named(cls.profiles(), name, "U-Net training profile")


@dataclass(frozen=True, eq=False)
class TouchImages:
    """Training touches on the gel grid: images and oracle targets (N touches, M frames)."""

    rgb: np.ndarray  # (N, H, W, 3) uint8
    frame: np.ndarray  # (N,) index into no_contact
    no_contact: np.ndarray  # (M, H, W, 3) uint8
    height_mm: np.ndarray  # (N, H, W) float16
    mask: np.ndarray  # (N, H, W) bool
    normal: np.ndarray  # (N, H, W, 3) int8, unit normal x 127
    holdout: np.ndarray  # (N,) bool

    def __len__(self) -> int:
        return len(self.rgb)


def load_touch_images(paths: Sequence[Path], sensor: str | None = None) -> TouchImages:
    """All touches of the datasets ``paths`` (schema v2, one sensor) as training arrays."""
    rgb, frame, frames, height, mask, normal, holdout = [], [], [], [], [], [], []
    for path in paths:
        with open_dataset(path) as ds:
            name = ds.sensor.get("name")
            if sensor is not None and name != sensor:
                raise TactbenchError(f"{path} holds touches of sensor {name}, not {sensor}; "
                                     "train one perception per sensor")
            sensor = name
            cam = VirtualCamera.from_sensor(ds.sensor)
            for oid in ds.object_ids:
                rec = ds.read(oid)
                t = rec.touches
                if t.no_contact is None:
                    raise TactbenchError(f"{path} has no no-contact frames (schema v1); "
                                         "regenerate it with this tactbench")
                frames.append(t.no_contact)
                for k in range(len(t)):
                    rgb.append(t.rgb[k])
                    frame.append(len(frames) - 1)
                    height.append((t.height[k] * 1e3).astype(np.float16))
                    mask.append(t.mask[k])
                    n = gel_view(t.normal[k], t.height[k], cam)
                    normal.append(np.round(n * 127).astype(np.int8))
                    holdout.append(rec.seed is not None and rec.seed % HOLDOUT_EVERY == 9)
    if not rgb:
        raise TactbenchError("the training datasets hold no touches")
    return TouchImages(np.stack(rgb), np.array(frame), np.stack(frames), np.stack(height),
                       np.stack(mask), np.stack(normal), np.array(holdout))


def _crops(data: TouchImages, idx: np.ndarray, config: UNetTrainConfig,
           rng: np.random.Generator) -> tuple[torch.Tensor, ...]:
    """Input (B, 8, c, c) and targets of random crops of the touches ``idx``."""
    h, w = data.rgb.shape[1:3]
    c = config.crop
    xs, hs, ns, ms = [], [], [], []
    for i in idx:
        rows, cols = np.nonzero(data.mask[i])
        if len(rows) and rng.random() < config.contact_crops:
            j = rng.integers(len(rows))
            r0, c0 = rows[j] - c // 2 + rng.integers(-c // 4, c // 4 + 1), cols[j] - c // 2
        else:
            r0, c0 = rng.integers(0, h - c + 1), rng.integers(0, w - c + 1)
        r0, c0 = int(np.clip(r0, 0, h - c)), int(np.clip(c0, 0, w - c))
        win = (slice(r0, r0 + c), slice(c0, c0 + c))
        full = input_channels(data.rgb[i][None], data.no_contact[data.frame[i]])
        xs.append(full[0, :, win[0], win[1]])
        hs.append(torch.from_numpy(data.height_mm[i][win].astype(np.float32)))
        ns.append(torch.from_numpy(data.normal[i][win].astype(np.float32) / 127.0))
        ms.append(torch.from_numpy(data.mask[i][win].astype(np.float32)))
    return (torch.stack(xs), torch.stack(hs)[:, None], torch.stack(ns).permute(0, 3, 1, 2),
            torch.stack(ms)[:, None])


def _geometry_losses(out: torch.Tensor, height: torch.Tensor, normal: torch.Tensor,
                     mask: torch.Tensor) -> dict[str, torch.Tensor]:
    """L1 of the heights and (1 - cos) of the normals on the ``mask`` pixels."""
    cos = (out[:, 1:4] * normal).sum(1, keepdim=True)
    return {
        "height": (out[:, :1] - height).abs().mean(),
        "normal": ((1.0 - cos) * mask).sum() / mask.sum().clamp_min(1.0),
    }


def unet_losses(out: torch.Tensor, height: torch.Tensor, normal: torch.Tensor,
                mask: torch.Tensor) -> dict[str, torch.Tensor]:
    """The three per-pixel losses of a batch (network output as TactileUNet returns it)."""
    return {**_geometry_losses(out, height, normal, mask),
            "mask": F.binary_cross_entropy_with_logits(out[:, 4:], mask)}


def distillation_losses(out: torch.Tensor, teacher: torch.Tensor,
                        mask: torch.Tensor) -> dict[str, torch.Tensor]:
    """The distances of a batch's outputs to the teacher's (both as TactileUNet returns them):
    the geometry terms of :func:`unet_losses` and L1 of the mask logits clamped at 10."""
    return {**_geometry_losses(out, teacher[:, :1], teacher[:, 1:4], mask),
            "mask": (out[:, 4:] - teacher[:, 4:]).abs().clamp(max=10.0).mean()}


def load_teacher(path: str | Path) -> TactileUNet:
    """The float network of a U-Net weights file, in eval mode."""
    try:
        saved = torch.load(path, weights_only=False)
        net = TactileUNet(UNetConfig.from_dict(saved["net"]))
        net.load_state_dict(saved["state_dict"])
    except (OSError, EOFError, KeyError, RuntimeError, TypeError, ValueError,
            pickle.UnpicklingError) as exc:
        raise TactbenchError(f"cannot read the teacher U-Net {path} ({exc}); give a weights "
                             "file of `tactbench perception train --kind unet`") from None
    return net.eval()


def _step_loss(model: TactileUNet, teacher: TactileUNet | None, config: UNetTrainConfig,
               batch: tuple[torch.Tensor, ...]) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """The weighted loss of one batch and its logged terms."""
    x, h, n, m = batch
    out = model(x)
    terms = unet_losses(out, h, n, m)
    total = (config.loss_height * terms["height"] + config.loss_normal * terms["normal"]
             + config.loss_mask * terms["mask"])
    if teacher is not None:
        with torch.no_grad():
            target = teacher(x)
        kd = distillation_losses(out, target, m)
        total = total + (config.distil_height * kd["height"] + config.distil_normal
                         * kd["normal"] + config.distil_mask * kd["mask"])
        terms = {**terms, **{f"distil_{k}": v for k, v in kd.items()}}
    return total, terms


def _save(path: Path, payload: dict) -> None:
    with written_atomically(path) as tmp:
        torch.save(payload, tmp)


def train_unet(data: TouchImages, config: UNetTrainConfig, checkpoint: Path,
               progress: Callable[[int, dict[str, float]], None] | None = None) -> dict:
    """Train (or resume from ``checkpoint``) and return the final checkpoint payload.

    The payload holds ``state_dict``, ``net`` (UNetConfig dict), ``train`` (this config),
    ``step``, ``losses`` (the mean loss terms between checkpoints) and ``seconds`` (training
    wall time). ``progress(step, losses)`` is called after each checkpoint.
    """
    teacher = load_teacher(config.distil_from) if config.distil_from else None
    torch.manual_seed(config.seed)
    model = TactileUNet(config.net)
    opt = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda s: 0.5 * (1.0 + math.cos(math.pi * min(s, config.steps) / config.steps)))
    state = {"step": 0, "losses": [], "seconds": 0.0}
    if checkpoint.is_file():
        saved = torch.load(checkpoint, weights_only=False)
        if saved.get("train") != config.to_dict():
            raise TactbenchError(f"checkpoint {checkpoint} was made with other settings; "
                                 "delete it or use another --out")
        model.load_state_dict(saved["state_dict"])
        opt.load_state_dict(saved["optimiser"])
        sched.load_state_dict(saved["scheduler"])
        state = {k: saved[k] for k in state}
    train_idx = np.flatnonzero(~data.holdout)
    model.train()
    window: list[dict[str, float]] = []
    start = time.perf_counter() - state["seconds"]
    while state["step"] < config.steps:
        step = state["step"]
        rng = np.random.default_rng([config.seed, step])
        batch = _crops(data, rng.choice(train_idx, config.batch), config, rng)
        total, terms = _step_loss(model, teacher, config, batch)
        opt.zero_grad(set_to_none=True)
        total.backward()
        opt.step()
        sched.step()
        window.append({k: float(v.detach()) for k, v in terms.items()})
        state["step"] = step + 1
        if state["step"] % config.checkpoint_every == 0 or state["step"] == config.steps:
            state["losses"].append({k: float(np.mean([w[k] for w in window]))
                                    for k in window[0]})
            window = []
            state["seconds"] = time.perf_counter() - start
            _save(checkpoint, {"state_dict": model.state_dict(), "optimiser": opt.state_dict(),
                               "scheduler": sched.state_dict(), "net": config.net.to_dict(),
                               "train": config.to_dict(), **state})
            if progress:
                progress(state["step"], state["losses"][-1])
    return torch.load(checkpoint, weights_only=False)


def calibration_images(data: TouchImages, count: int = CALIBRATION) -> torch.Tensor:
    """(count, 8, H, W) input channels of training touches spread evenly over ``data`` (the
    activation ranges of the integer program come from them)."""
    train = np.flatnonzero(~data.holdout) if (~data.holdout).any() else np.arange(len(data))
    pick = train[np.linspace(0, len(train) - 1, min(count, len(train))).astype(int)]
    return torch.cat([input_channels(data.rgb[i][None], data.no_contact[data.frame[i]])
                      for i in pick])


def make_program(payload: dict, data: TouchImages) -> IntegerUNet:
    """The integer program of a checkpoint payload's network, calibrated on ``data``."""
    model = TactileUNet(UNetConfig.from_dict(payload["net"]))
    model.load_state_dict(payload["state_dict"])
    return integer_unet(model, calibration_images(data))


def choose_mask_logit(program: IntegerUNet, data: TouchImages, batch: int = 8) -> float:
    """The MASK_LOGITS value with the best mean mask IoU of the program on the held-out
    touches of ``data`` (the network over-calls contact where the gel is only dragged along,
    so the best threshold sits above 0)."""
    scores = np.zeros(len(MASK_LOGITS))
    idx = np.flatnonzero(data.holdout) if data.holdout.any() else np.arange(len(data))
    for start in range(0, len(idx), batch):
        part = idx[start:start + batch]
        logits = np.concatenate([
            run_program(program, input_integers(data.rgb[i][None],
                                                data.no_contact[data.frame[i]],
                                                program.config.pool))[:, 4] for i in part])
        truth = data.mask[part]
        for j, tau in enumerate(MASK_LOGITS):
            m = logits > tau
            scores[j] += float(((m & truth).sum((1, 2)) /
                                np.maximum((m | truth).sum((1, 2)), 1)).sum())
    return MASK_LOGITS[int(np.argmax(scores))]


def write_weights(payload: dict, program: IntegerUNet, sensor: str, out: Path,
                  data: list[str], mask_logit: float) -> dict:
    """Write the weights file (the network and its integer program); returns its manifest
    entry."""
    out.parent.mkdir(parents=True, exist_ok=True)
    _save(out, {"kind": "unet", "sensor": sensor, "net": payload["net"],
                "mask_logit": mask_logit, "state_dict": payload["state_dict"],
                "program": program.to_dict()})
    return {"kind": "unet", "sensor": sensor, "data": data, "train": payload["train"],
            "steps": payload["step"], "wall_time_s": round(payload["seconds"], 1),
            "losses": payload["losses"], "mask_logit": mask_logit}
