"""Multi-resolution hash encoding (instant-NGP) in pure PyTorch, with progressive level unlocking.

Level ``l`` (0-based) has resolution ``R_l = floor(base_resolution * per_level_scale**l)``
cells per axis over [0, 1]^3, i.e. ``(R_l + 1)^3`` grid vertices. A level whose vertices fit
the table (``(R_l + 1)^3 <= 2**log2_table``) is stored densely (one entry per vertex, index
``i + (R+1) j + (R+1)^2 k``); finer levels use the instant-NGP spatial hash
``(i * 1) ^ (j * 2654435761) ^ (k * 805459861) mod 2**log2_table``. Features are the
trilinear interpolation of the 8 corner entries. All levels live in one parameter ``table``
(rows ``offsets[l] : offsets[l] + sizes[l]`` for level ``l``), initialised uniform(-1e-4, 1e-4).

Progressive unlocking (threestudio's ProgressiveBandHashGrid, as in the TouchAnything config):
``active_levels(step) = min(start_level + max(step - update_start, 0) // update_every, levels)``;
locked levels output exact zeros (and get zero gradient).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F  # noqa: N812 - the usual alias
from torch import Tensor, nn
from torch.autograd.function import once_differentiable

from reconstruct.geometry import hash_kernels
from tactbench.errors import TactbenchError, named

PRIMES = (1, 2654435761, 805459861)


@dataclass(frozen=True)
class HashGridConfig:
    """Hash-grid settings (defaults: TouchAnything's public stage-1 config, table 2^19).

    levels: number of resolution levels; features: features per level;
    log2_table: log2 of the per-level table size (hashed levels); base_resolution: cells per
    axis of level 0; per_level_scale: resolution growth per level; start_level: levels
    active at the start; update_every: steps between unlocking one more level;
    update_start: step at which unlocking begins.
    """

    levels: int = 16
    features: int = 2
    log2_table: int = 19
    base_resolution: int = 16
    per_level_scale: float = 1.447
    start_level: int = 8
    update_every: int = 400
    update_start: int = 1000

    def __post_init__(self) -> None:
        checks = [
            (self.levels >= 1, "levels must be >= 1"),
            (self.features >= 1, "features must be >= 1"),
            (4 <= self.log2_table <= 26, "log2_table must be in [4, 26]"),
            (self.base_resolution >= 1, "base_resolution must be >= 1"),
            (self.per_level_scale >= 1.0, "per_level_scale must be >= 1"),
            (1 <= self.start_level <= self.levels, "start_level must be in [1, levels]"),
            (self.update_every >= 1, "update_every must be >= 1"),
            (self.update_start >= 0, "update_start must be >= 0"),
        ]
        for ok, msg in checks:
            if not ok:
                raise TactbenchError(f"bad hash-grid config: {msg}; fix HashGridConfig")

    @property
    def table_size(self) -> int:
        """Entries per hashed level (2**log2_table)."""
        return 1 << self.log2_table

    def resolutions(self) -> list[int]:
        """Cells per axis of each level: floor(base * scale**l)."""
        return [
            int(math.floor(self.base_resolution * self.per_level_scale**lvl + 1e-9))
            for lvl in range(self.levels)
        ]

    def active_levels(self, step: int) -> int:
        """Number of unlocked levels at optimisation step ``step``."""
        extra = max(int(step) - self.update_start, 0) // self.update_every
        return min(self.start_level + extra, self.levels)

    @property
    def out_dim(self) -> int:
        """Width of the encoding: levels * features."""
        return self.levels * self.features


PROFILES: dict[str, HashGridConfig] = {
    # TouchAnything's public stage-1 grid, 16 levels from 16 to 4084 cells per axis; table 2^19
    # here (6.3 M entries; 5 dense levels), 2^20 in the paper's config ("paper-2^20": 12.1 M
    # entries, also 5 dense levels). 8 levels at first, all 16 on from step 4200.
    "paper": HashGridConfig(),
    "paper-2^20": HashGridConfig(log2_table=20),
    # Sized for 2 CPU cores: 8 levels from 16 to 273 cells per axis (finest cell 1/136 of the
    # bound radius), 2^17 table (3 dense levels, 0.73 M entries); 4 levels at first, +1 every
    # 150 steps from step 300 (all on at step 900). ~4x cheaper than "paper" per point.
    "cpu-fast": HashGridConfig(
        levels=8,
        features=2,
        log2_table=17,
        base_resolution=16,
        per_level_scale=1.5,
        start_level=4,
        update_every=150,
        update_start=300,
    ),
}


def get_grid_profile(name: str) -> HashGridConfig:
    """The named HashGridConfig (``PROFILES``)."""
    return named(PROFILES, name, "hash-grid profile")


class _Lookup(torch.autograd.Function):
    """Weighted sums of table rows: ``out[m] = sum_k w[m, k] table[idx[m, k]]`` (M, F).

    Forward through ``embedding_bag`` (one fused gather-and-sum, ~4x faster than gathering
    (M, 8, F) rows); backward scatters ``w x grad`` into the table (as ``index_select``'s
    backward) and, where ``w`` needs it, ``grad_w[m, k] = grad[m] . table[idx[m, k]]``. That
    backward is built of differentiable ops, so double backward (autograd normals) works;
    without double backward (float32, two features) a compiled kernel gives its bits in one
    pass (``hash_kernels.lookup_backward``).
    """

    @staticmethod
    def forward(ctx, table: Tensor, idx: Tensor, w: Tensor) -> Tensor:
        ctx.save_for_backward(table, idx, w)
        return F.embedding_bag(idx, table, per_sample_weights=w, mode="sum")

    @staticmethod
    def backward(ctx, grad: Tensor) -> tuple[Tensor | None, None, Tensor | None]:
        table, idx, w = ctx.saved_tensors
        if (not torch.is_grad_enabled() and table.dtype == torch.float32 and table.shape[1] == 2
                and all(ctx.needs_input_grad[i] for i in (0, 2))):  # no double backward
            g_table, g_w = torch.zeros(table.shape), torch.empty(w.shape)
            hash_kernels.lookup_backward(table.detach().numpy(), idx.contiguous().numpy(),
                                         w.detach().contiguous().numpy(),
                                         grad.contiguous().numpy(), g_table.numpy(),
                                         g_w.numpy())
            return g_table, None, g_w
        g_table = g_w = None
        if ctx.needs_input_grad[0]:
            rows = (grad[:, None, :] * w[..., None]).reshape(-1, table.shape[1])
            g_table = table.new_zeros(table.shape).index_add_(0, idx.reshape(-1), rows)
        if ctx.needs_input_grad[2]:
            g_w = (table[idx] * grad[:, None, :]).sum(-1)
        return g_table, None, g_w


class _CompiledLookup(torch.autograd.Function):
    """The encoding of float32 points that need no gradient, by the compiled kernels of
    :mod:`reconstruct.geometry.hash_kernels` (the torch path's bits; table gradient only)."""

    @staticmethod
    def forward(ctx, table: Tensor, x: Tensor, levels: tuple, active: int) -> Tensor:
        x = x.detach().contiguous()
        out = torch.zeros(x.shape[0], len(levels[0]) * table.shape[1])
        hash_kernels.encode(x.numpy(), *levels, active, table.detach().numpy(), out.numpy())
        ctx.save_for_backward(x)
        ctx.levels, ctx.active, ctx.table_shape = levels, active, table.shape
        return out

    @staticmethod
    @once_differentiable
    def backward(ctx, grad: Tensor) -> tuple[Tensor | None, None, None, None]:
        if not ctx.needs_input_grad[0]:
            return None, None, None, None
        (x,) = ctx.saved_tensors
        g_table = torch.zeros(ctx.table_shape)
        hash_kernels.scatter_grad(x.numpy(), *ctx.levels, ctx.active,
                                  grad.contiguous().numpy(), g_table.numpy())
        return g_table, None, None, None


class HashEncoding(nn.Module):
    """Multi-resolution hash encoding: (N, 3) points in [0, 1]^3 -> (N, levels * features).

    Inputs outside [0, 1] are clamped (their gradient w.r.t. x is then zero). Output is
    level-major (level 0 features first). Works in the dtype of the module (call
    ``.double()`` for float64 checks). ``seed`` fixes the table's initial values.
    """

    def __init__(self, config: HashGridConfig | None = None, seed: int = 0) -> None:
        super().__init__()
        self.config = config or HashGridConfig()
        cfg = self.config
        res = cfg.resolutions()
        sizes, offsets, dense = [], [], []
        total = 0
        for r in res:
            is_dense = (r + 1) ** 3 <= cfg.table_size
            size = (r + 1) ** 3 if is_dense else cfg.table_size
            sizes.append(size)
            offsets.append(total)
            dense.append(is_dense)
            total += size
        self.resolutions: list[int] = res
        self.sizes: list[int] = sizes
        self.offsets: list[int] = offsets
        self.dense: list[bool] = dense
        gen = torch.Generator().manual_seed(int(seed))
        table = torch.empty(total, cfg.features).uniform_(-1e-4, 1e-4, generator=gen)
        self.table = nn.Parameter(table)
        # per-level arrays of the compiled path: resolution, dense, hash mask, first row
        self._levels = (np.array(res, np.int64), np.array(dense, np.bool_),
                        np.array(sizes, np.int64) - 1, np.array(offsets, np.int64))
        self._active = cfg.active_levels(0)  # as at step 0; set_step / set_active change it

    # -- progressive unlocking -------------------------------------------------------------
    @property
    def active(self) -> int:
        """Levels currently unlocked (the rest output zeros)."""
        return self._active

    def active_levels(self, step: int) -> int:
        """Levels unlocked at ``step`` (does not change the module)."""
        return self.config.active_levels(step)

    def set_step(self, step: int) -> int:
        """Unlock the levels due at ``step``; returns the number of active levels."""
        self._active = self.config.active_levels(step)
        return self._active

    def set_active(self, levels: int) -> None:
        """Force the number of active levels (1..levels), e.g. all of them for evaluation."""
        if not 1 <= levels <= self.config.levels:
            raise TactbenchError(
                f"active levels must be in [1, {self.config.levels}], got {levels}"
            )
        self._active = int(levels)

    @property
    def out_dim(self) -> int:
        return self.config.out_dim

    def finest_active_cell(self) -> float:
        """Cell size of the finest active level, as a fraction of the [0, 1] cube side."""
        return 1.0 / self.resolutions[self._active - 1]

    # -- forward ---------------------------------------------------------------------------
    def _level_index_weight(self, x: Tensor, lvl: int) -> tuple[Tensor, Tensor]:
        """Global table rows (8, N) and trilinear weights (8, N) of level ``lvl``.

        Corner order k = 4 bx + 2 by + bz, with b = 0 the lower and b = 1 the upper corner.
        Points run along the last axis, so every op is vectorised over them.
        """
        r = self.resolutions[lvl]
        pos = x.t() * r  # (3, N)
        base = torch.floor(pos).clamp_(0, r - 1)  # x == 1 uses the last cell
        frac = pos - base  # differentiable w.r.t. x
        ib = base.long()
        corner = torch.stack((ib, ib + 1), 1)  # (3, 2, N)
        cx, cy, cz = corner[0], corner[1], corner[2]  # (2, N) each
        if self.dense[lvl]:
            s = r + 1
            idx = cx[:, None, None] + s * cy[None, :, None] + (s * s) * cz[None, None, :]
        else:
            hx, hy, hz = cx * PRIMES[0], cy * PRIMES[1], cz * PRIMES[2]
            idx = hx[:, None, None] ^ hy[None, :, None] ^ hz[None, None, :]
            idx = idx & (self.sizes[lvl] - 1)
        w0 = 1.0 - frac
        wx = torch.stack((w0[0], frac[0]))
        wy = torch.stack((w0[1], frac[1]))
        wz = torch.stack((w0[2], frac[2]))
        w = wx[:, None, None] * wy[None, :, None] * wz[None, None, :]
        return idx.reshape(8, -1) + self.offsets[lvl], w.reshape(8, -1)

    def forward(self, x: Tensor) -> Tensor:
        """x: (N, 3) in [0, 1]^3 -> (N, levels * features); locked levels are zero."""
        if x.ndim != 2 or x.shape[1] != 3:
            raise TactbenchError(
                f"hash encoding expects points of shape (N, 3), got {tuple(x.shape)}"
            )
        cfg = self.config
        n = x.shape[0]
        x = x.to(self.table.dtype).clamp(0.0, 1.0)
        na = self._active
        if x.dtype == torch.float32 and not x.requires_grad:
            return _CompiledLookup.apply(self.table, x, self._levels, na)
        idx_w = [self._level_index_weight(x, lvl) for lvl in range(na)]
        idx = torch.stack([iw[0] for iw in idx_w]).permute(2, 0, 1)  # (N, na, 8)
        w = torch.stack([iw[1] for iw in idx_w]).permute(2, 0, 1)  # (N, na, 8)
        out = _Lookup.apply(self.table, idx.reshape(-1, 8), w.reshape(-1, 8))
        out = out.reshape(n, na * cfg.features)
        if na < cfg.levels:
            pad = out.new_zeros(n, (cfg.levels - na) * cfg.features)
            out = torch.cat((out, pad), 1)
        return out
