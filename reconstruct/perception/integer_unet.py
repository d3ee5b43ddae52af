"""The perception U-Net as an integer program (``integer.py``): the same bits on every CPU.

Every convolution's sum is exact in float32, its batch norm folded in; the decoder's 2x
bilinear upsampling (weights 1/4, 3/4) is exact too, then rounded. The head's integer sums are
upsampled to the image with integer weights and turned into heights, normals and mask logits
in float64. ``integer_unet`` makes the program from a trained TactileUNet (activation scales
from calibration images); ``run_program`` runs it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F  # noqa: N812 - the usual name

from reconstruct.perception.integer import (
    LEVELS,
    activation_units,
    integer_weights,
    requantised,
)
from reconstruct.perception.kernels import block_inputs, head_outputs
from reconstruct.perception.unet import DIFF_SCALE, TactileUNet, UNetConfig


@dataclass(frozen=True, eq=False)
class IntConv:
    """One 3x3 convolution (``groups`` of them side by side), its batch norm and ReLU in
    integers.

    ``weight`` (C_out, C_in / groups, 3, 3) float32 holds integers; the next activation is
    ``clamp(round(conv(q) * scale + offset), 0, 255)`` with ``scale``, ``offset`` (1, C_out, 1, 1).
    """

    weight: torch.Tensor
    stride: int
    scale: torch.Tensor
    offset: torch.Tensor
    groups: int = 1

    def __call__(self, q: torch.Tensor) -> torch.Tensor:
        acc = F.conv2d(q, self.weight, None, self.stride, 1, 1, self.groups)
        return requantised(acc, self.scale, self.offset)

    @classmethod
    def side_by_side(cls, convs: list[IntConv], groups: int) -> IntConv:
        """The convolutions of several decoders' level as one (their outputs stacked)."""
        return cls(torch.cat([c.weight for c in convs]), convs[0].stride,
                   torch.cat([c.scale for c in convs], 1),
                   torch.cat([c.offset for c in convs], 1), groups)


@dataclass(frozen=True, eq=False)
class IntegerUNet:
    """The program of one network for images of (rows, cols) pixels.

    Attributes:
        config: the network's shape.
        rows, cols: image size the program was made for.
        encoder: per level, its convolutions.
        decoder: per decoder level, the convolution of every decoder side by side (the first
            takes the shared input, the others one group per decoder: its upsampled level
            below and the skip).
        heads: per decoder, (n, C, 1, 1) float32 integer weights of its 1x1 head.
        head_scale, head_offset: (5,) float64: output = head sum * scale + offset.
    """

    config: UNetConfig
    rows: int
    cols: int
    encoder: tuple[tuple[IntConv, ...], ...]
    decoder: tuple[IntConv, ...]
    heads: tuple[torch.Tensor, ...]
    head_scale: np.ndarray
    head_offset: np.ndarray

    def to_dict(self) -> dict:
        convs = [c for level in self.encoder for c in level] + list(self.decoder)
        return {"rows": self.rows, "cols": self.cols,
                "levels": [len(level) for level in self.encoder],
                "weights": [c.weight for c in convs], "strides": [c.stride for c in convs],
                "groups": [c.groups for c in convs],
                "scales": [c.scale for c in convs], "offsets": [c.offset for c in convs],
                "heads": list(self.heads), "head_scale": torch.from_numpy(self.head_scale),
                "head_offset": torch.from_numpy(self.head_offset)}

    @classmethod
    def from_dict(cls, config: UNetConfig, d: dict) -> IntegerUNet:
        convs = [IntConv(w, int(s), a, b, int(g)) for w, s, a, b, g in
                 zip(d["weights"], d["strides"], d["scales"], d["offsets"], d["groups"],
                     strict=True)]
        encoder, at = [], 0
        for n in d["levels"]:
            encoder.append(tuple(convs[at:at + n]))
            at += n
        return cls(config, int(d["rows"]), int(d["cols"]), tuple(encoder), tuple(convs[at:]),
                   tuple(d["heads"]), d["head_scale"].numpy(), d["head_offset"].numpy())


def input_integers(rgb: np.ndarray, no_contact: np.ndarray, pool: int) -> torch.Tensor:
    """(K, 8, H / pool, W / pool) float32 integers: pool x pool sums of 2 x image - 255, image -
    no-contact frame, 2 x column - (W - 1) and 2 x row - (H - 1) (``input_channels`` in
    :func:`input_units`, summed instead of averaged)."""
    return torch.from_numpy(block_inputs(np.ascontiguousarray(rgb, np.uint8),
                                         np.ascontiguousarray(no_contact, np.uint8), pool))


def input_units(rows: int, cols: int, pool: int) -> tuple[np.ndarray, np.ndarray]:
    """(8,) value of one input integer in ``input_channels`` units (pool averaging included),
    and (8,) the largest magnitude each channel's integer can take."""
    unit = np.array([1 / 510] * 3 + [DIFF_SCALE] * 3 + [1 / max(cols - 1, 1),
                                                        1 / max(rows - 1, 1)]) / pool ** 2
    bound = np.array([255.0] * 6 + [cols - 1, rows - 1]) * pool ** 2
    return unit, bound


def run_program(program: IntegerUNet, q: torch.Tensor) -> np.ndarray:
    """(K, 5, H, W) float64 raw outputs at the image resolution from ``input_integers``:
    height before softplus (mm), normal before normalising, mask logit."""
    feats = []
    q = q.contiguous(memory_format=torch.channels_last)  # oneDNN's fast layout; same sums
    for level in program.encoder:
        for conv in level:
            q = conv(q)
        feats.append(q)
    n = len(program.heads)
    for k, (conv, skip) in enumerate(zip(program.decoder, feats[-2::-1], strict=False)):
        up = F.interpolate(q, scale_factor=2, mode="bilinear", align_corners=False).round_()
        parts = up.chunk(n, 1) if k else (up,)
        q = conv(torch.cat([t for part in parts for t in (part, skip)], 1))
    sums = [F.conv2d(part, head) for part, head in zip(q.chunk(n, 1), program.heads,
                                                          strict=True)]
    f = program.config.out_stride
    return head_outputs(torch.cat(sums, 1).contiguous().numpy(), f,
                        program.head_scale / (2 * f) ** 2, program.head_offset)


def integer_unet(model: TactileUNet, calibration: torch.Tensor) -> IntegerUNet:
    """The program of a trained ``model`` for images the size of ``calibration`` ((N, 8, H, W)
    ``input_channels`` of training images): batch norm folded into the convolutions, each
    channel's activation scale from the calibration images (``activation_units``)."""
    config: UNetConfig = model.config
    rows, cols = calibration.shape[-2:]
    if rows % config.multiple or cols % config.multiple:
        raise ValueError(f"images of {rows}x{cols} pixels: both sides must be multiples of "
                         f"{config.multiple} for this network")
    units = iter(_activation_units(model, calibration))
    unit, bound = input_units(rows, cols, config.pool)
    encoder, feats = [], []
    for level in model.encoder:
        convs = []
        for w, b, stride in _folded(level):
            out = next(units)
            convs.append(_int_conv(w, b, stride, unit, bound, out))
            unit, bound = out, np.full(len(out), LEVELS)
        encoder.append(tuple(convs))
        feats.append(unit)
    decoders, heads, scales = [], [], []
    for decoder, head in zip(model.decoders, model.heads, strict=True):
        convs, unit = [], feats[-1]
        for level, skip in zip(decoder, feats[-2::-1], strict=False):
            (w, b, stride), = _folded(level)
            unit = np.concatenate([unit, skip])
            out = next(units)
            convs.append(_int_conv(w, b, stride, unit, np.full(len(unit), LEVELS), out))
            unit = out
        decoders.append(convs)
        w = head.weight.detach().double().numpy() * unit[None, :, None, None]
        q, scale = integer_weights(w, np.full(len(unit), LEVELS))
        heads.append(torch.from_numpy(q.astype(np.float32)))
        scales.append(scale)
    offset = torch.cat([h.bias.detach() for h in model.heads]).double().numpy()
    decoder = tuple(IntConv.side_by_side(list(convs), 1 if k == 0 else len(decoders))
                    for k, convs in enumerate(zip(*decoders, strict=True)))
    return IntegerUNet(config, int(rows), int(cols), tuple(encoder), decoder, tuple(heads),
                       np.concatenate(scales), offset)


def _folded(level: nn.Sequential) -> list[tuple[np.ndarray, np.ndarray, int]]:
    """(weight, bias, stride) float64 of each conv of a level with its batch norm folded in."""
    mods = list(level)
    out = []
    for conv, bn in zip(mods[0::3], mods[1::3], strict=True):
        gain = (bn.weight / torch.sqrt(bn.running_var + bn.eps)).detach().double()
        w = conv.weight.detach().double() * gain[:, None, None, None]
        b = bn.bias.detach().double() - bn.running_mean.double() * gain
        out.append((w.numpy(), b.numpy(), int(conv.stride[0])))
    return out


def _activation_units(model: TactileUNet, x: torch.Tensor) -> list[np.ndarray]:
    """Per ReLU of the network in call order, (C,) value of one activation integer."""
    units: list[np.ndarray] = []

    def hook(_module: nn.Module, _inputs: tuple, out: torch.Tensor) -> None:
        flat = out.detach().transpose(0, 1).reshape(out.shape[1], -1).numpy()
        units.append(activation_units(flat))

    relus = [m for m in model.modules() if isinstance(m, nn.ReLU)]
    handles = [m.register_forward_hook(hook) for m in relus]
    try:
        with torch.inference_mode():
            model.eval().double().raw(x.double())
    finally:
        for h in handles:
            h.remove()
        model.float()
    return units


def _int_conv(w: np.ndarray, b: np.ndarray, stride: int, unit: np.ndarray, bound: np.ndarray,
              out: np.ndarray) -> IntConv:
    """IntConv of a folded conv whose inputs are integers of ``unit`` (per input channel, at
    most ``bound``), its outputs integers of ``out`` (per output channel)."""
    q, scale = integer_weights(w * unit[None, :, None, None], bound)

    def col(v: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(v.astype(np.float32)).view(1, -1, 1, 1)

    return IntConv(torch.from_numpy(q.astype(np.float32)), stride, col(scale / out),
                   col(b / out))
