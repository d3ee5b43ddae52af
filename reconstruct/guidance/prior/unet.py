"""Small pixel-space epsilon-prediction UNet, conditioned on the timestep and a prompt vector.

``(B, C, H, W)`` noisy images in [-1, 1] (C = ``image_channels``), ``(B,)`` integer timesteps and
``(B, cond_dim)`` prompt vectors -> predicted noise ``(B, C, H, W)``. Levels halve the
resolution (one per entry of ``channels``); each level has ``blocks`` residual blocks whose
GroupNorm output is modulated by the summed time + prompt embedding (scale and shift, as in
improved DDPM); self-attention runs on the lowest resolution. H and W must be divisible by
``2 ** (len(channels) - 1)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F  # noqa: N812 - the usual alias
from torch import Tensor, nn


@dataclass(frozen=True)
class UNetConfig:
    """Architecture. channels: width per level (32x32 input -> 32, 16, 8 px levels);
    blocks: residual blocks per level; groups: GroupNorm groups; image_channels: channels of
    the images (3: a normal map; 4: a normal map and its nearness, see
    :func:`reconstruct.render.encode_nearness`)."""

    channels: tuple[int, ...] = (32, 64, 128)
    blocks: int = 1
    groups: int = 8
    image_channels: int = 3


def timestep_embedding(t: Tensor, dim: int) -> Tensor:
    """(B,) timesteps -> (B, dim) sinusoidal features (transformer positional form)."""
    half = dim // 2
    freqs = torch.exp(-math.log(10000.0) * torch.arange(half, dtype=torch.float32) / half)
    args = t.float()[:, None] * freqs[None]
    return torch.cat([torch.cos(args), torch.sin(args)], dim=1)


class ResBlock(nn.Module):
    def __init__(self, c_in: int, c_out: int, emb_dim: int, groups: int) -> None:
        super().__init__()
        self.norm1 = nn.GroupNorm(groups, c_in)
        self.conv1 = nn.Conv2d(c_in, c_out, 3, padding=1)
        self.emb = nn.Linear(emb_dim, 2 * c_out)
        self.norm2 = nn.GroupNorm(groups, c_out)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, padding=1)
        self.skip = nn.Conv2d(c_in, c_out, 1) if c_in != c_out else nn.Identity()
        nn.init.zeros_(self.conv2.weight)
        nn.init.zeros_(self.conv2.bias)

    def forward(self, x: Tensor, emb: Tensor) -> Tensor:
        h = self.conv1(F.silu(self.norm1(x)))
        scale, shift = self.emb(emb)[:, :, None, None].chunk(2, dim=1)
        h = self.norm2(h) * (1 + scale) + shift
        return self.skip(x) + self.conv2(F.silu(h))


class Attention(nn.Module):
    def __init__(self, c: int, groups: int, heads: int = 4) -> None:
        super().__init__()
        self.norm = nn.GroupNorm(groups, c)
        self.attn = nn.MultiheadAttention(c, heads, batch_first=True)

    def forward(self, x: Tensor) -> Tensor:
        b, c, h, w = x.shape
        s = self.norm(x).flatten(2).transpose(1, 2)
        out, _ = self.attn(s, s, s, need_weights=False)
        return x + out.transpose(1, 2).reshape(b, c, h, w)


class UNet(nn.Module):
    """See the module docstring; cond_dim: size of the prompt vectors."""

    def __init__(self, config: UNetConfig, cond_dim: int) -> None:
        super().__init__()
        self.config = config
        ch, g = config.channels, config.groups
        emb = 4 * ch[0]
        self.time = nn.Sequential(nn.Linear(ch[0], emb), nn.SiLU(), nn.Linear(emb, emb))
        self.cond = nn.Sequential(nn.Linear(cond_dim, emb), nn.SiLU(), nn.Linear(emb, emb))
        self.inp = nn.Conv2d(config.image_channels, ch[0], 3, padding=1)
        self.down = nn.ModuleList()
        skips = [ch[0]]
        c = ch[0]
        for level, width in enumerate(ch):
            for _ in range(config.blocks):
                self.down.append(ResBlock(c, width, emb, g))
                c = width
                skips.append(c)
            if level < len(ch) - 1:
                self.down.append(nn.Conv2d(c, c, 3, stride=2, padding=1))
                skips.append(c)
        self.mid1 = ResBlock(c, c, emb, g)
        self.mid_attn = Attention(c, g)
        self.mid2 = ResBlock(c, c, emb, g)
        self.up = nn.ModuleList()
        for level, width in reversed(list(enumerate(ch))):
            for _ in range(config.blocks + 1):
                self.up.append(ResBlock(c + skips.pop(), width, emb, g))
                c = width
            if level > 0:
                self.up.append(nn.Upsample(scale_factor=2, mode="nearest"))
        self.out = nn.Sequential(nn.GroupNorm(g, c), nn.SiLU(),
                                 nn.Conv2d(c, config.image_channels, 3, padding=1))
        nn.init.zeros_(self.out[-1].weight)
        nn.init.zeros_(self.out[-1].bias)

    def forward(self, x: Tensor, t: Tensor, cond: Tensor) -> Tensor:
        emb = self.time(timestep_embedding(t, self.config.channels[0])) + self.cond(cond)
        h = self.inp(x)
        hs = [h]
        for layer in self.down:
            h = layer(h, emb) if isinstance(layer, ResBlock) else layer(h)
            hs.append(h)
        h = self.mid2(self.mid_attn(self.mid1(h, emb)), emb)
        for layer in self.up:
            if isinstance(layer, ResBlock):
                h = layer(torch.cat([h, hs.pop()], dim=1), emb)
            else:
                h = layer(h)
        return self.out(h)
