"""The ``tactbench`` subcommands this package adds: ``prior render | train | sample`` (the
embedded shape prior), ``perception train | eval`` (``reconstruct.perception.cli``) and
``baseline train touchsdf`` (the learned baseline's weights).

``tactbench`` finds them through the ``tactbench.commands`` entry point (:func:`add_commands`),
as it finds the methods through ``tactbench.methods``, so it runs without this package.
Handlers import torch and the models lazily, so ``tactbench --help`` stays fast.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

from tactbench.errors import TactbenchError


def given(args: argparse.Namespace, *names: str) -> dict:
    """The options among ``names`` that were given (not None): the rest keep their config's
    default, which is defined once, in the config dataclass."""
    return {n: getattr(args, n) for n in names if getattr(args, n) is not None}


def _cmd_render(args: argparse.Namespace) -> int:
    from reconstruct.guidance.prior.data import (
        PriorDataConfig,
        parse_categories,
        render_training_set,
    )

    cats = parse_categories(args.categories)
    cfg = PriorDataConfig(categories=cats, nearness=args.nearness,
                          **given(args, "shapes", "views", "resolution", "seed"))
    t0 = time.perf_counter()
    say = None if args.quiet else (lambda m: print(f"  {m}", flush=True))
    out = render_training_set(cfg, args.out, say)
    n = len(cats) * cfg.shapes * cfg.views
    print(f"wrote {out}: {n} normal maps {cfg.resolution}x{cfg.resolution} of {len(cats)} "
          f"categories x {cfg.shapes} shapes x {cfg.views} views in "
          f"{time.perf_counter() - t0:.0f} s")
    return 0


def _md5(path: str) -> str:
    import hashlib

    h = hashlib.md5()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _init_record(path: str) -> dict:
    """What a warm start began from: the file, its md5 and its own manifest (if beside it)."""
    manifest = Path(path).with_name("manifest.json")
    record = {"file": Path(path).name, "md5": _md5(path)}
    if manifest.is_file():
        record["manifest"] = json.loads(manifest.read_text())
    return record


def _cmd_train(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from reconstruct.guidance.prior.model import default_weights, load_prior
    from reconstruct.guidance.prior.train import PriorData, PriorTrainConfig, train_prior

    data = PriorData.load(args.data)
    init = load_prior(args.init) if args.init else None
    base = PriorTrainConfig().model  # the architecture, with the data's side and channels
    model = dataclasses.replace(
        base, resolution=int(data.images.shape[3]),
        unet=dataclasses.replace(base.unet, image_channels=int(data.images.shape[-1])))
    cfg = PriorTrainConfig(model=model, **given(args, "steps", "batch", "lr", "threads", "seed"))
    out = Path(args.out) if args.out else default_weights()
    bar = None  # made at the first step: an error before it prints one line only

    def progress(step: int, loss: float) -> None:
        nonlocal bar
        if bar is None:
            bar = tqdm(total=cfg.steps, desc="prior", unit="step", disable=args.quiet)
        bar.n = step
        bar.set_postfix(loss=f"{loss:.4f}", refresh=False)
        bar.refresh()

    log = train_prior(data, cfg, out, progress, init)
    if bar is not None:
        bar.close()
    command = (f"tactbench prior train --data {Path(args.data).name} --steps {cfg.steps} "
               f"--batch {cfg.batch} --lr {cfg.lr:g} --threads {cfg.threads} --seed {cfg.seed}"
               + (f" --init {Path(args.init).name}" if init else ""))
    manifest = {
        "weights": out.name,
        "command": command,
        **({"init": _init_record(args.init)} if init else {}),
        "data": {"file": str(args.data), "md5": _md5(args.data),
                 "command": f"tactbench prior render --out {Path(args.data).name} "
                            f"--shapes {data.images.shape[1]} --views {data.images.shape[2]} "
                            f"--resolution {data.images.shape[3]}"
                            + (" --nearness" if data.images.shape[-1] == 4 else ""),
                 "categories": list(data.categories),
                 "shapes_per_category": int(data.images.shape[1]),
                 "views_per_shape": int(data.images.shape[2]),
                 "resolution": int(data.images.shape[3]),
                 "seeds": "the first shapes_per_category of tactbench.shapes.train_seeds()"},
        **{k: log[k] for k in ("steps", "final_loss", "val_loss", "wall_seconds", "threads",
                               "code_version", "torch", "loss_curve_per_100_steps", "config")},
        "size_bytes": out.stat().st_size,
    }
    (out.parent / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB): {cfg.steps} steps, final loss "
          f"{log['final_loss']:.4f}, held-out loss {log['val_loss']}, "
          f"{log['wall_seconds'] / 60:.1f} min")
    return 0


def save_image_grid(images, labels: list[str], path: str) -> None:
    """(P, N, H, W, 3) images in [0, 1] -> a PNG with one labelled row per prompt."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n_rows, n_cols = images.shape[:2]
    fig, axes = plt.subplots(n_rows, n_cols, figsize=(1.2 * n_cols, 1.3 * n_rows), squeeze=False)
    for i in range(n_rows):
        for j in range(n_cols):
            axes[i, j].imshow(images[i, j], interpolation="nearest")
            axes[i, j].set_axis_off()
        axes[i, 0].set_title(labels[i], loc="left", fontsize=8)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _cmd_sample(args: argparse.Namespace) -> int:
    import numpy as np
    import torch

    from reconstruct.guidance.prior.diffusion import ddim_sample
    from reconstruct.guidance.prior.model import load_prior

    if args.n < 1 or args.steps < 1:
        raise TactbenchError("--n and --steps must be >= 1")
    model = load_prior(args.weights)
    torch.set_num_threads(args.threads)
    rows = []
    for prompt in args.prompt:
        unknown = model.vocab.unknown(prompt)
        if unknown:
            print(f"warning: the prior does not know the words {', '.join(unknown)} "
                  f"(they become <unk>) in {prompt!r}")
        g = torch.Generator().manual_seed(args.seed)
        r, c = model.config.resolution, model.config.unet.image_channels
        with torch.no_grad():
            x = ddim_sample(model, model.embed([prompt]), model.embed([""]),
                            model.alphas_cumprod, (args.n, c, r, r), args.steps, args.scale, g)
        x = (x + 1) / 2
        if model.config.nearness:  # the normal map, and beside it the nearness in grey
            x = torch.cat([x[:, :3], x[:, 3:].expand(-1, 3, -1, -1)], dim=3)
        rows.append(x.permute(0, 2, 3, 1).numpy())
    save_image_grid(np.stack(rows), args.prompt, args.out)
    print(f"wrote {args.out}: {len(rows)} prompt(s) x {args.n} samples")
    return 0


def _cmd_train_touchsdf(args: argparse.Namespace) -> int:
    from reconstruct.methods.touchsdf.train import main as train_main

    return train_main(args.extra)


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    """The ``tactbench.commands`` entry point: add this package's subcommands."""
    from reconstruct.perception.cli import add_perceive_command, add_perception_commands

    add_prior_commands(subparsers)
    add_perception_commands(subparsers)
    add_perceive_command(subparsers)
    base = subparsers.add_parser("baseline", help="train the learned baselines' shipped weights")
    base_sub = base.add_subparsers(dest="baseline_command", required=True)
    train = base_sub.add_parser("train", help="reproduce a baseline's weights in assets/")
    train_sub = train.add_subparsers(dest="baseline", required=True)
    tsdf = train_sub.add_parser("touchsdf", add_help=False,
                                help="DeepSDF auto-decoders per category (--help for options)")
    tsdf.set_defaults(func=_cmd_train_touchsdf, passes_extra=True)


def add_prior_commands(subparsers: argparse._SubParsersAction) -> None:
    """Add ``prior`` with its ``render``, ``train`` and ``sample`` subcommands."""
    p = subparsers.add_parser("prior", help="the embedded normal-map diffusion prior")
    sub = p.add_subparsers(dest="prior_command", required=True)
    r = sub.add_parser("render", help="render the prior's training normal maps (train seeds)")
    r.add_argument("--out", default="prior_data.npz", help="output .npz (resumable)")
    r.add_argument("--categories", default="all",
                   help="comma list; 'all': the 12 shape categories, 'hull': their convex "
                   "hulls (e.g. all,hull)")
    r.add_argument("--shapes", type=int, help="shapes per category (default: PriorDataConfig's)")
    r.add_argument("--views", type=int, help="views per shape")
    r.add_argument("--resolution", type=int, help="image side (px)")
    r.add_argument("--seed", type=int, help="camera seed")
    r.add_argument("--nearness", action="store_true",
                   help="a fourth channel: the nearness map (a prior that sees depth)")
    r.add_argument("--quiet", action="store_true")
    r.set_defaults(func=_cmd_render)
    t = sub.add_parser("train", help="train the prior (reproduces assets/prior/prior.pt)")
    t.add_argument("--data", default="prior_data.npz", help="file from `tactbench prior render`")
    t.add_argument("--out", default=None, help="weights file (default: assets/prior/prior.pt)")
    t.add_argument("--steps", type=int,
                   help="optimisation steps (unset options: PriorTrainConfig's defaults, those "
                   "of the shipped weights)")
    t.add_argument("--batch", type=int, help="images per step")
    t.add_argument("--lr", type=float, help="peak AdamW learning rate")
    t.add_argument("--init", default=None,
                   help="start from this prior.pt (same architecture) instead of from scratch")
    t.add_argument("--threads", type=int, help="torch threads")
    t.add_argument("--seed", type=int, help="batches, prompts and noise")
    t.add_argument("--quiet", action="store_true")
    t.set_defaults(func=_cmd_train)
    s = sub.add_parser("sample", help="draw normal maps (and nearness maps, for a prior that has "
                       "them) for prompts into a PNG grid")
    s.add_argument("prompt", nargs="+", help='one or more prompts, e.g. "a bottle" "an airplane"')
    s.add_argument("--out", default="prior_samples.png", help="PNG file")
    s.add_argument("--n", type=int, default=8, help="samples per prompt")
    s.add_argument("--steps", type=int, default=50, help="DDIM steps")
    s.add_argument("--scale", type=float, default=1.0,
                   help="classifier-free guidance scale (1: conditional model only; the small "
                   "prior over-saturates and bloats shapes at 3 and above)")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--threads", type=int, default=2)
    s.add_argument("--weights", default=None, help="prior.pt (default: the shipped weights)")
    s.set_defaults(func=_cmd_sample)
