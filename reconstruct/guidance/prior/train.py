"""Training the embedded prior (``tactbench prior train``): resumable, seeded, on the CPU.

Each step draws a batch of training renders, gives each the class prompt ("a mug"), its shape's
detailed caption or the empty prompt (rates in :class:`PriorTrainConfig`; the empty prompt
teaches the unconditional model classifier-free guidance needs), and minimises the DDPM noise
MSE of the UNet and the text encoder together (AdamW, linear warm-up then cosine decay). An
exponential moving average (EMA) of the weights is what gets saved. A checkpoint
(``<out>.ckpt``) is written every ``checkpoint_every`` steps and picked up on rerun with the
same settings, so an interrupted run loses at most that many steps. A run can start from an
earlier prior's weights (``init``: fine-tuning on a larger training set) instead of from scratch.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from reconstruct.guidance.prior.data import class_prompt
from reconstruct.guidance.prior.diffusion import denoising_loss, noise_errors
from reconstruct.guidance.prior.model import PriorConfig, PriorModel, save_atomically, save_prior
from reconstruct.guidance.prior.text import Vocabulary
from tactbench.errors import TactbenchError

CODE_VERSION = "prior-1"


@dataclass(frozen=True)
class PriorTrainConfig:
    """Training settings (defaults: the shipped weights).

    steps, batch: optimisation steps and images per step; lr, warmup, lr_final: peak AdamW
    learning rate, linear warm-up steps, final factor of the cosine decay; ema: EMA decay;
    caption_rate / empty_rate: fraction of samples given the detailed caption / the empty
    prompt (the rest get the class prompt); val_shapes: last shapes per category held out for
    the validation loss; checkpoint_every: steps between checkpoints; threads: torch threads;
    seed: batches, prompts and noise; model: the architecture.
    """

    steps: int = 6000
    batch: int = 48
    lr: float = 5e-4
    warmup: int = 200
    lr_final: float = 0.05
    ema: float = 0.999
    caption_rate: float = 0.45
    empty_rate: float = 0.1
    val_shapes: int = 4
    checkpoint_every: int = 250
    threads: int = 2
    seed: int = 0
    model: PriorConfig = field(default_factory=PriorConfig)

    def __post_init__(self) -> None:
        if self.steps < 1 or self.batch < 1 or self.threads < 1:
            raise TactbenchError("prior training needs steps, batch and threads >= 1")
        if not (0 <= self.caption_rate and 0 <= self.empty_rate
                and self.caption_rate + self.empty_rate <= 1):
            raise TactbenchError("caption_rate and empty_rate must be >= 0 and sum to <= 1")


@dataclass(frozen=True)
class PriorData:
    """Renders as the model sees them: images (C, S, V, R, R, 3 or 4) uint8, captions (C, S),
    categories (C,)."""

    images: np.ndarray
    captions: np.ndarray
    categories: tuple[str, ...]

    @classmethod
    def load(cls, path: str | os.PathLike) -> PriorData:
        try:
            with np.load(path) as z:
                return cls(z["images"], z["captions"].astype(str),
                           tuple(str(c) for c in z["categories"]))
        except (OSError, KeyError, ValueError) as exc:
            raise TactbenchError(f"'{path}' is not a prior training set ({exc}); render one "
                                 "with `tactbench prior render --out FILE`") from None

    def vocabulary(self) -> Vocabulary:
        classes = [class_prompt(c) for c in self.categories]
        return Vocabulary.from_captions([*classes, *self.captions.reshape(-1)])


def to_model_space(images: np.ndarray | torch.Tensor) -> torch.Tensor:
    """uint8 (..., R, R, K) renders -> float32 (..., K, R, R) in [-1, 1]."""
    x = torch.as_tensor(np.asarray(images), dtype=torch.float32) / 127.5 - 1.0
    return x.movedim(-1, -3)


def draw_prompts(data: PriorData, cat: np.ndarray, shape: np.ndarray, rng: np.random.Generator,
                 caption_rate: float, empty_rate: float) -> list[str]:
    """Class prompt, detailed caption or "" per sample (rates as in PriorTrainConfig)."""
    u = rng.random(len(cat))
    out = []
    for c, s, x in zip(cat, shape, u, strict=True):
        if x < empty_rate:
            out.append("")
        elif x < empty_rate + caption_rate:
            out.append(str(data.captions[c, s]))
        else:
            out.append(class_prompt(data.categories[c]))
    return out


@torch.no_grad()
def validation_loss(model: PriorModel, data: PriorData, shapes: slice, prompt: str = "class",
                    per_t: int = 8, seed: int = 0, max_images: int = 192) -> float:
    """Noise MSE on the renders of ``shapes`` (per category) with fixed t and noise.

    prompt: "class" (the right class prompt), "empty", or "wrong" (the next category's
    prompt). t runs over ``per_t`` evenly spaced values; the same seed gives the same number.
    """
    rng = np.random.default_rng(seed)
    imgs = data.images[:, shapes]
    c_idx = np.repeat(np.arange(imgs.shape[0]), imgs.shape[1] * imgs.shape[2])
    flat = imgs.reshape(-1, *imgs.shape[-3:])
    pick = rng.permutation(len(flat))[:max_images]
    x0, cats = to_model_space(flat[pick]), c_idx[pick]
    n = len(data.categories)
    names = {"class": cats, "wrong": (cats + 1) % n}
    prompts = ([""] * len(cats) if prompt == "empty"
               else [class_prompt(data.categories[c]) for c in names[prompt]])
    cond = model.embed(prompts)
    ts = torch.linspace(20, model.config.timesteps - 20, per_t).long().tolist()
    errors = noise_errors(model, x0, cond, model.alphas_cumprod, ts,
                          torch.Generator().manual_seed(seed))
    return sum(errors) / per_t


def widened(state: dict[str, torch.Tensor], target: dict[str, torch.Tensor]
            ) -> dict[str, torch.Tensor]:
    """``state`` of a UNet with fewer image channels, fitted to ``target``'s shapes: the
    input convolution's new channels get zero weights (the old features are unchanged) and
    the output's new channels ``target``'s (fresh, zero) rows."""
    state = dict(state)
    w_in, w_out, b_out = "unet.inp.weight", "unet.out.2.weight", "unet.out.2.bias"
    c = state[w_in].shape[1]
    state[w_in] = torch.cat([state[w_in], torch.zeros_like(target[w_in][:, c:])], 1)
    state[w_out] = torch.cat([state[w_out], target[w_out][c:]], 0)
    state[b_out] = torch.cat([state[b_out], target[b_out][c:]], 0)
    return state


def warm_start(model: PriorModel, init: PriorModel) -> None:
    """Copy ``init``'s weights into ``model`` (same architecture, or one with more image
    channels: :func:`widened`, or another image side: no weight depends on it); word
    embeddings go by word, so a vocabulary that gained words keeps the known ones and the
    new ones their fresh init."""
    narrow = dataclasses.replace(model.config.unet,
                                 image_channels=init.config.unet.image_channels)
    if dataclasses.replace(model.config, unet=narrow,
                           resolution=init.config.resolution) != init.config \
            or init.config.unet.image_channels > model.config.unet.image_channels:
        raise TactbenchError("the --init prior has another architecture than this training "
                             "run; start from scratch or pass a prior of the same config")
    state = dict(init.state_dict())
    if init.config.unet.image_channels < model.config.unet.image_channels:
        state = widened(state, model.state_dict())
    old = state.pop("text.embed.weight")
    rows = model.state_dict()["text.embed.weight"].clone()
    index = {w: i for i, w in enumerate(init.vocab.tokens)}
    for i, w in enumerate(model.vocab.tokens):
        if w in index:
            rows[i] = old[index[w]]
    state["text.embed.weight"] = rows
    model.load_state_dict(state)


def weights_digest(model: torch.nn.Module) -> str:
    """md5 of the model's state (names, shapes and values): which weights a run started from."""
    h = hashlib.md5()
    for name, value in model.state_dict().items():
        h.update(f"{name}{tuple(value.shape)}".encode())
        h.update(value.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


def _lr_factor(step: int, cfg: PriorTrainConfig) -> float:
    if step < cfg.warmup:
        return (step + 1) / cfg.warmup
    p = (step - cfg.warmup) / max(cfg.steps - cfg.warmup, 1)
    return cfg.lr_final + (1 - cfg.lr_final) * 0.5 * (1 + math.cos(math.pi * p))


def _make_folder(out: Path) -> None:
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise TactbenchError(f"cannot write the prior to '{out}' ({exc.strerror}); pass a "
                             "writable --out") from None


def train_prior(data: PriorData, cfg: PriorTrainConfig, out: str | os.PathLike,
                progress: Callable[[int, float], None] | None = None,
                init: PriorModel | None = None) -> dict[str, Any]:
    """Train and write the EMA weights to ``out`` (resuming ``<out>.ckpt``); returns the log.

    init: start from these weights (same config) instead of a fresh model; their digest joins
    the checkpoint key, so a checkpoint of another start is not resumed."""
    out = Path(out)
    ckpt = out.with_name(out.name + ".ckpt")
    _make_folder(out)
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    if data.images.shape[-1] != cfg.model.unet.image_channels:
        raise TactbenchError(f"the training set has {data.images.shape[-1]} channels and the "
                             f"model {cfg.model.unet.image_channels}; set the model's "
                             "image_channels to the data's")
    model = PriorModel(cfg.model, data.vocabulary())
    if init is not None:
        warm_start(model, init)
    ema = copy.deepcopy(model).requires_grad_(False)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=0.0)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: _lr_factor(s, cfg))
    start = None if init is None else weights_digest(init)
    key = repr((cfg, data.images.shape, CODE_VERSION, start))
    g, rng = torch.Generator().manual_seed(cfg.seed), np.random.default_rng(cfg.seed)
    log: dict[str, Any] = {"loss_curve_per_100_steps": [], "seconds": 0.0, "init": start}
    step, acc = 0, []
    if ckpt.is_file():
        state = torch.load(ckpt, map_location="cpu", weights_only=False)
        if state.get("key") == key:
            model.load_state_dict(state["model"])
            ema.load_state_dict(state["ema"])
            opt.load_state_dict(state["opt"])
            sched.load_state_dict(state["sched"])
            g.set_state(state["g"])
            rng.bit_generator.state = state["rng"]
            step, log, acc = state["step"], state["log"], state["acc"]
    n_cat, n_shape, n_view = data.images.shape[:3]
    n_train = n_shape - cfg.val_shapes
    if n_train < 1:
        raise TactbenchError(f"the training set has {n_shape} shapes per category; need more "
                             f"than val_shapes={cfg.val_shapes}")
    t0 = time.perf_counter() - log["seconds"]
    model.train()
    while step < cfg.steps:
        c = rng.integers(n_cat, size=cfg.batch)
        s = rng.integers(n_train, size=cfg.batch)
        v = rng.integers(n_view, size=cfg.batch)
        prompts = draw_prompts(data, c, s, rng, cfg.caption_rate, cfg.empty_rate)
        x0 = to_model_space(data.images[c, s, v])
        loss = denoising_loss(model, x0, model.embed(prompts), model.alphas_cumprod, g)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        sched.step()
        decay = min(cfg.ema, (1 + step) / (10 + step))
        with torch.no_grad():
            for pe, pm in zip(ema.parameters(), model.parameters(), strict=True):
                pe.lerp_(pm, 1 - decay)
        acc.append(float(loss.detach()))
        step += 1
        if step % 100 == 0 or step == cfg.steps:
            log["loss_curve_per_100_steps"].append(round(float(np.mean(acc)), 5))
            acc = []
        if progress is not None:
            progress(step, float(loss.detach()))
        if step % cfg.checkpoint_every == 0 or step == cfg.steps:
            log["seconds"] = time.perf_counter() - t0
            state = {"key": key, "model": model.state_dict(), "ema": ema.state_dict(),
                     "opt": opt.state_dict(), "sched": sched.state_dict(), "g": g.get_state(),
                     "rng": rng.bit_generator.state, "step": step, "log": log, "acc": acc}
            save_atomically(state, ckpt)
    ema.eval()
    val = slice(n_shape - cfg.val_shapes, n_shape) if cfg.val_shapes else slice(0, n_shape)
    log.update(steps=cfg.steps, final_loss=log["loss_curve_per_100_steps"][-1],
               val_loss={p: round(validation_loss(ema, data, val, p), 5)
                         for p in ("class", "wrong", "empty")},
               wall_seconds=round(time.perf_counter() - t0, 1), threads=cfg.threads,
               config=dataclasses.asdict(cfg), code_version=CODE_VERSION,
               torch=str(torch.__version__))
    save_prior(ema, out, {"train_log": log})
    return log
