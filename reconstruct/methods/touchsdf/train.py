"""Training of the auto-decoders (``tactbench baseline train touchsdf``).

``train(category, config, out_dir, seed)`` samples (or reads from the cache) the SDF samples of
the first ``config.n_shapes`` training seeds, fits decoder and codes jointly with the clamped
L1 loss and the code regulariser (DeepSDF), writes ``out_dir/<category>.npz`` and records the
run in ``out_dir/manifest.json``. ``category`` ``"all"`` (``ALL_MODEL``) trains one decoder on
the first ``n_shapes`` training seeds of each of the twelve training categories together: the
model ``touchsdf`` uses for an object of a category it has no decoder for.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from reconstruct.files import written_atomically
from reconstruct.methods.touchsdf.config import ALL_MODEL, CODE_VERSION, TrainConfig
from reconstruct.methods.touchsdf.data import category_samples, training_seeds
from reconstruct.methods.touchsdf.mesh import decode_mesh, emd_meshes
from reconstruct.methods.touchsdf.model import Decoder, save_model, weights_dir
from reconstruct.threads import torch_threads
from tactbench.errors import TactbenchError
from tactbench.shapes import CATEGORIES, PRIOR_CATEGORIES, make_shape

Progress = Callable[[float, str], None]


def _lr_factor(step: int, steps: int) -> float:
    return 0.5 ** sum(step >= f * steps for f in (0.5, 0.75, 0.9))


def fit_decoder(
    data: np.ndarray, config: TrainConfig, seed: int, progress: Progress | None = None
) -> tuple[Decoder, np.ndarray, dict[str, Any]]:
    """Fit a decoder and one code per shape to ``data`` (S, N, 4) [x, y, z, sdf].

    Returns the decoder, the codes (S, L) and a log: losses, steps done, wall time.
    """
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    n_shapes, n_samples, _ = data.shape
    lat = config.decoder.latent_dim
    decoder = Decoder(config.decoder, use_weight_norm=True)
    codes = torch.nn.Parameter(torch.randn(n_shapes, lat, generator=gen) * config.code_init_std)
    opt = torch.optim.Adam([
        {"params": decoder.parameters(), "lr": config.lr_decoder},
        {"params": [codes], "lr": config.lr_codes},
    ])
    base_lr = [config.lr_decoder, config.lr_codes]
    tensor = torch.from_numpy(data)
    b = min(config.shapes_per_batch, n_shapes)
    delta = config.clamp
    start = time.monotonic()
    limit = config.max_minutes * 60 if config.max_minutes > 0 else math.inf
    losses: list[float] = []
    steps_done = 0
    stopped_early = False
    for step in range(config.steps):
        for g, lr in zip(opt.param_groups, base_lr, strict=True):
            g["lr"] = lr * _lr_factor(step, config.steps)
        shapes = torch.randperm(n_shapes, generator=gen)[:b]
        idx = torch.randint(0, n_samples, (b, config.points_per_shape), generator=gen)
        batch = tensor[shapes[:, None], idx].reshape(-1, 4)
        z = codes[shapes].repeat_interleave(config.points_per_shape, dim=0)
        pred = decoder(z, batch[:, :3])
        l1 = (pred.clamp(-delta, delta) - batch[:, 3].clamp(-delta, delta)).abs().mean()
        ramp = min(1.0, (step + 1) / max(1.0, config.code_reg_ramp * config.steps))
        reg = config.code_reg * ramp * codes[shapes].pow(2).sum(dim=1).mean()
        opt.zero_grad(set_to_none=True)
        (l1 + reg).backward()
        opt.step()
        losses.append(float(l1.detach()))
        steps_done = step + 1
        if progress is not None and (step % 50 == 0 or step == config.steps - 1):
            tail = float(np.mean(losses[-50:]))
            progress(steps_done / config.steps, f"step {steps_done}/{config.steps} L1 {tail:.5f}")
        if time.monotonic() - start > limit:
            stopped_early = True
            break
    tail = max(1, min(100, steps_done // 20))
    log = {
        "steps_done": steps_done,
        "stopped_early": stopped_early,
        "final_loss": float(np.mean(losses[-tail:])),
        "loss_curve": [float(np.mean(losses[i:i + 100])) for i in range(0, len(losses), 100)],
        "fit_seconds": round(time.monotonic() - start, 1),
    }
    return decoder, codes.detach().numpy().copy(), log


def train(
    category: str,
    config: TrainConfig | None = None,
    out_dir: Path | None = None,
    seed: int = 0,
    progress: Progress | None = None,
    cache_dir: Path | None = None,
    n_eval: int = 4,
) -> dict[str, Any]:
    """Train the auto-decoder of ``category``; write ``<out_dir>/<category>.npz`` + manifest.

    Returns the manifest entry: data seeds, samples, steps, final loss (clamped L1, normalised
    units, mean of the last steps), wall time, code version, config, and the EMD (2048 points,
    normalised units) of the learned codes' meshes (marching cubes at 96^3) to the first
    ``n_eval`` training shapes (for ``all``: the first of each member category), beside the EMD
    of each shape to a resample of itself (the floor).
    """
    if category not in (*CATEGORIES, ALL_MODEL):
        raise TactbenchError(f"unknown category '{category}'; choose from "
                             f"{', '.join(CATEGORIES)} or {ALL_MODEL}")
    config = config or TrainConfig()
    out_dir = Path(out_dir) if out_dir is not None else weights_dir()
    t0 = time.monotonic()
    seeds = training_seeds(config.n_shapes)
    members = PRIOR_CATEGORIES if category == ALL_MODEL else (category,)
    shapes = [(c, s) for c in members for s in seeds]

    def on_data(i: int, n: int) -> None:
        if progress is not None and (i % 10 == 0 or i == n):
            progress(0.0, f"{category}: SDF samples {i}/{n}")

    with torch_threads(config.threads):
        data = np.concatenate([category_samples(c, seeds, config.sample, cache_dir, on_data)
                               for c in members])
        t_data = time.monotonic() - t0
        sub = None if progress is None else (lambda f, m: progress(f, f"{category}: {m}"))
        decoder, codes, log = fit_decoder(data, config, seed, sub)
        plain = Decoder.from_plain_state(config.decoder, decoder.plain_state())
        fit_emd, floor = [], []
        evaluated = (range(min(n_eval, len(seeds))) if len(members) == 1
                     else range(0, len(shapes), len(seeds)))  # all: the first of each member
        for i in evaluated:
            gt = make_shape(*shapes[i])
            fit_emd.append(emd_meshes(decode_mesh(plain, codes[i], 96), gt, 2048, seed=int(i)))
            floor.append(emd_meshes(gt, gt, 2048, seed=int(i)))
    save_model(out_dir / f"{category}.npz", decoder, codes, [s for _, s in shapes])
    entry = {
        "category": category,
        "categories": list(members),
        "code_version": CODE_VERSION,
        "seed": seed,
        "data_seeds": [seeds[0], seeds[-1]],
        "n_shapes": len(shapes),
        "samples_per_shape": config.sample.n_samples,
        "steps": log["steps_done"],
        "stopped_early": log["stopped_early"],
        "final_loss": round(log["final_loss"], 6),
        "loss_curve_per_100_steps": [round(v, 6) for v in log["loss_curve"]],
        "train_fit_emd": [round(v, 5) if np.isfinite(v) else None for v in fit_emd],
        "train_fit_emd_floor": [round(v, 5) for v in floor],
        "data_seconds": round(t_data, 1),
        "fit_seconds": log["fit_seconds"],
        "wall_seconds": round(time.monotonic() - t0, 1),
        "threads": config.threads,
        "torch": torch.__version__,
        "config": config.to_dict(),
    }
    _update_manifest(out_dir, entry)
    return entry


def _update_manifest(out_dir: Path, entry: dict[str, Any]) -> None:
    path = out_dir / "manifest.json"
    manifest: dict[str, Any] = {}
    if path.is_file():
        try:
            manifest = json.loads(path.read_text())
        except ValueError:
            manifest = {}
    manifest.setdefault("categories", {})[entry["category"]] = entry
    manifest["command"] = "tactbench baseline train touchsdf"
    manifest["files"] = sorted(f"{c}.npz" for c in manifest["categories"])
    with written_atomically(path) as tmp:
        tmp.write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")


def build_parser(parser: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    """Arguments of ``tactbench baseline train touchsdf`` (added to ``parser`` if given)."""
    p = parser or argparse.ArgumentParser(
        prog="tactbench baseline train touchsdf",
        description="Train the TouchSDF-style DeepSDF auto-decoders, one per category.")
    p.add_argument("--categories", default=",".join(CATEGORIES),
                   help=f"comma list of categories (default: all six); '{ALL_MODEL}' trains one "
                        "decoder on the twelve training categories together")
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default: the shipped assets/touchsdf)")
    p.add_argument("--minutes", type=float, default=None,
                   help="wall-time cap per category for the fit (default: none, run all steps)")
    p.add_argument("--steps", type=int, default=None, help="optimiser steps per category")
    p.add_argument("--shapes", type=int, default=None,
                   help="training shapes per category (for 'all': per member category)")
    p.add_argument("--seed", type=int, default=0, help="training seed (codes, batches)")
    p.add_argument("--cache", type=Path, default=None,
                   help="SDF sample cache (default: ~/.cache/tactbench/sdf)")
    p.add_argument("--threads", type=int, default=None, help="torch threads (default 1)")
    return p


def main(argv: list[str] | None = None) -> int:
    """Command-line entry: train the requested categories in turn, print one line each."""
    args = build_parser().parse_args(argv)
    cats = [c.strip().lower() for c in str(args.categories).split(",") if c.strip()]
    bad = [c for c in cats if c not in (*CATEGORIES, ALL_MODEL)]
    if bad or not cats:
        raise TactbenchError(
            f"unknown categories {', '.join(bad) or '(none)'}; choose from {', '.join(CATEGORIES)} "
            f"or {ALL_MODEL}")
    over: dict[str, Any] = {}
    if args.minutes is not None:
        over["max_minutes"] = float(args.minutes)
    if args.steps is not None:
        over["steps"] = int(args.steps)
    if args.shapes is not None:
        over["n_shapes"] = int(args.shapes)
    if args.threads is not None:
        over["threads"] = int(args.threads)
    config = TrainConfig(**over)

    def progress(fraction: float, message: str) -> None:
        print(f"  [{fraction * 100:5.1f}%] {message}", flush=True)

    for cat in cats:
        e = train(cat, config, args.out, args.seed, progress, args.cache)
        fit = np.mean([np.inf if v is None else v for v in e["train_fit_emd"]])
        print(f"{cat}: {e['steps']} steps, final loss {e['final_loss']:.5f}, train-fit EMD "
              f"{fit:.4f} (floor {np.mean(e['train_fit_emd_floor']):.4f}), "
              f"{e['wall_seconds']:.0f} s", flush=True)
    return 0


if __name__ == "__main__":  # python -m reconstruct.methods.touchsdf.train
    raise SystemExit(main())
