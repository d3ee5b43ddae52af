"""Fitting the ``mlp-poisson`` perception: the gradient MLP from images of known gel shape.

Any tactbench dataset (schema v2) is training data: each touch gives its image, the no-contact
frame and the gel surface that was rendered (``gel``), whose central differences are the
per-pixel gradient targets. Simulated touches give the shipped default; ball presses of a real
sensor, written as a dataset by ``tactbench calibrate --presses-out``, give a sensor's own (its
training presses only: the held-out ones stay for ``perception eval``). The contact-mask
fraction is then chosen on the same touches (best mean IoU with ``mask``).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from reconstruct.perception.mlp_poisson import (
    GradientMLP,
    MLPPoisson,
    MLPPoissonConfig,
    block_features,
    block_gradients,
    deformed_box,
    integer_mlp,
)
from tactbench.dataset import open_dataset, press_objects
from tactbench.errors import TactbenchError

MASK_FRACTIONS = (0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.5)


def gradient_samples(paths: Sequence[Path], per_touch: int, seed: int,
                     config: MLPPoissonConfig) -> tuple[np.ndarray, np.ndarray, dict]:
    """(N, 5) features and (N, 2) gradient targets of pixel blocks sampled from every touch of
    ``paths``, three quarters inside each touch's deformed box; and the sensor description."""
    rng = np.random.default_rng(seed)
    feats, targets, sensor = [], [], None
    for path in paths:
        with open_dataset(path) as ds:
            if sensor is not None and ds.sensor != sensor:
                raise TactbenchError(f"{path} is of another sensor; fit one sensor at a time")
            sensor = ds.sensor
            for oid in press_objects(ds, "train"):
                t = ds.read(oid).touches
                if t.no_contact is None:
                    raise TactbenchError(f"{path} has no no-contact frames (schema v1); "
                                         "regenerate it with this tactbench")
                for k in range(len(t)):
                    f = block_features(t.rgb[k], t.no_contact, config.pool)
                    g = block_gradients(t.gel[k], sensor["pixel_size"], config.pool)
                    box = deformed_box(t.rgb[k], t.no_contact, config)
                    r0, r1, c0, c1 = box or (0, f.shape[0], 0, f.shape[1])
                    n_in = per_touch * 3 // 4 if box else 0
                    rows = np.concatenate([rng.integers(r0, r1, n_in),
                                           rng.integers(0, f.shape[0], per_touch - n_in)])
                    cols = np.concatenate([rng.integers(c0, c1, n_in),
                                           rng.integers(0, f.shape[1], per_touch - n_in)])
                    feats.append(f[rows, cols])
                    targets.append(g[rows, cols])
    if not feats:
        raise TactbenchError("the training datasets hold no touches")
    return (np.concatenate(feats).astype(np.float32), np.concatenate(targets).astype(np.float32),
            sensor)


def fit_mlp(features: np.ndarray, targets: np.ndarray, hidden: int, steps: int = 4000,
            batch: int = 8192, lr: float = 3e-3, seed: int = 0) -> tuple[GradientMLP, list]:
    """Adam on the mean squared gradient error (cosine lr decay); returns model and losses."""
    torch.manual_seed(seed)
    model = GradientMLP(hidden)
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
    x, y = torch.from_numpy(features), torch.from_numpy(targets)
    g = torch.Generator().manual_seed(seed)
    losses, window = [], []
    for _ in range(steps):
        idx = torch.randint(len(x), (batch,), generator=g)
        loss = ((model(x[idx]) - y[idx]) ** 2).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        window.append(loss.item())
        if len(window) == 100:
            losses.append(float(np.mean(window)))
            window = []
    return model, losses


def choose_mask_fraction(perception: MLPPoisson, paths: Sequence[Path], touches: int) -> float:
    """The MASK_FRACTIONS value with the best mean mask IoU on the first touches of ``paths``."""
    c = perception.config
    raw = MLPPoisson(perception.program, replace(c, mask_fraction=0.0, mask_min=0.0),
                     perception.pixel_size)
    scores = np.zeros(len(MASK_FRACTIONS))
    for path in paths:
        with open_dataset(path) as ds:
            for oid in press_objects(ds, "train"):
                t = ds.read(oid, min(touches, ds.n_touches(oid))).touches
                height = raw(t.rgb, t.no_contact).height
                top = height.reshape(len(t), -1).max(axis=1)[:, None, None]
                for j, frac in enumerate(MASK_FRACTIONS):
                    m = height > np.maximum(frac * top, c.mask_min)
                    inter = (m & t.mask).sum((1, 2))
                    scores[j] += float(np.mean(inter / np.maximum((m | t.mask).sum((1, 2)), 1)))
    return MASK_FRACTIONS[int(np.argmax(scores))]


def train_mlp_poisson(paths: Sequence[Path], out: Path, config: MLPPoissonConfig | None = None,
                      per_touch: int = 2000, seed: int = 0, steps: int = 4000) -> dict:
    """Fit, choose the mask fraction, write ``out`` and return its manifest entry."""
    config = config or MLPPoissonConfig()
    start = time.perf_counter()
    x, y, sensor = gradient_samples(paths, per_touch, seed, config)
    model, losses = fit_mlp(x, y, config.hidden, steps=steps, seed=seed)
    program = integer_mlp(model, x, sensor["rows"], sensor["cols"], config.pool)
    perception = MLPPoisson(program, config, sensor["pixel_size"])
    config = replace(config, mask_fraction=choose_mask_fraction(perception, paths, 4))
    out.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"kind": "mlp-poisson", "sensor": sensor["name"], "config": config.to_dict(),
                "state_dict": model.state_dict(), "program": program.to_dict()}, out)
    return {"kind": "mlp-poisson", "sensor": sensor["name"], "data": [str(p) for p in paths],
            "samples": len(x), "config": config.to_dict(), "losses": losses,
            "wall_time_s": round(time.perf_counter() - start, 1)}
