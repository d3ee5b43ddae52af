"""The SDS step of stage 1: the guidance's gradient, capped against the tactile one.

On a guided step the tactile gradient is already in the parameters' ``.grad``. The step
renders the guided views (:mod:`reconstruct.stage1.guided_views`), backpropagates
``weight x guidance(images).loss`` alone, and combines the two gradients: with
``grad_ratio > 0`` the SDS gradient is scaled down so that its norm is at most that fraction of
the tactile gradient's norm (norms over all parameters); with ``lr_factor > 0`` it takes its own
AdamW step (learning rates ``lr_factor`` x the tactile ones) and the shared step sees the
tactile gradient alone. With ``levels`` L the SDS gradient keeps only the hash-table rows of the
grid's L coarsest levels (and the MLP's) before the norms are taken. With ``views.trace_grid``
the renders sphere-trace a :class:`~reconstruct.geometry.GridSDF` copy of the field, resampled
every ``views.trace_every`` guided steps.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import torch
from scipy.spatial import cKDTree
from torch import Tensor

from reconstruct.geometry import GridSDF, SceneBound, SDFField
from reconstruct.guidance import Guidance, GuidanceConfig
from reconstruct.render import NeuSConfig, inv_s_from_variance
from reconstruct.stage1.guided_views import guidance_images


@dataclass(frozen=True)
class Guided:
    """What stage 1 needs to be guided: a ready backend, the prompt and the settings."""

    backend: Guidance
    prompt: str
    config: GuidanceConfig

    def nearness(self) -> bool:
        """Whether the backend's prior sees a nearness channel besides the normal map."""
        return bool(getattr(self.backend, "nearness", False))

    def takes_steps(self) -> bool:
        """Whether SDS acts at all (neither the config nor the backend is ``none``)."""
        return self.config.backend != "none" and getattr(self.backend, "name", "") != "none"


def copy_grads(params: list[Tensor]) -> list[Tensor]:
    """Detached copies of the parameters' gradients (zeros where there is none)."""
    return [p.grad.detach().clone() if p.grad is not None else torch.zeros_like(p)
            for p in params]


def grad_norm(grads: list[Tensor]) -> float:
    """The L2 norm over all the tensors of ``grads``."""
    return math.sqrt(sum(float((g * g).sum()) for g in grads))


def capped_scale(n_tactile: float, n_sds: float, ratio: float) -> float:
    """Factor on the SDS gradient so that its norm is at most ``ratio`` x the tactile norm
    (1 when it already is, or when ``ratio`` is 0: no cap)."""
    if ratio > 0 and n_sds > ratio * n_tactile:
        return ratio * n_tactile / n_sds
    return 1.0


def coarse_only(grads: list[Tensor], params: list[Tensor], field: SDFField, levels: int
                ) -> None:
    """Zero, in place, the rows of the field's hash-table levels from ``levels`` on in
    ``grads`` (one gradient per tensor of ``params``)."""
    enc = field.encoding
    if levels < len(enc.offsets):
        k = next(i for i, p in enumerate(params) if p is enc.table)
        grads[k][enc.offsets[levels]:] = 0.0


class SplitGradients(NamedTuple):
    """The tactile and guidance gradients of one step (per parameter), their norms and the
    :func:`capped_scale` factor on the guidance one."""

    tactile: list[Tensor]
    guidance: list[Tensor]
    n_tactile: float
    n_guidance: float
    scale: float


def guidance_gradient(params: list[Tensor], backward: Callable[[], Any], ratio: float,
                      restrict: Callable[[list[Tensor]], None] | None = None
                      ) -> tuple[SplitGradients, Any]:
    """Separate the guidance gradient from the tactile one already in the ``params``' ``.grad``:
    copy the tactile gradients, clear them, call ``backward`` (render, guidance loss,
    ``.backward()``), copy the guidance gradients and let ``restrict`` edit them in place
    (before the norms). Returns them (:class:`SplitGradients`, cap ``ratio``) and what
    ``backward`` returned; ``.grad`` is left holding the guidance one."""
    g_tac = copy_grads(params)
    for p in params:
        p.grad = None
    out = backward()
    g_sds = copy_grads(params)
    if restrict is not None:
        restrict(g_sds)
    n_tac, n_sds = grad_norm(g_tac), grad_norm(g_sds)
    return SplitGradients(g_tac, g_sds, n_tac, n_sds, capped_scale(n_tac, n_sds, ratio)), out


class SDSStep:
    """The guided part of a stage-1 step, with its own AdamW state when ``lr_factor > 0``."""

    def __init__(self, guided: Guided, points: Any, groups: list[dict], betas: tuple,
                 renderer: NeuSConfig, margin: float) -> None:
        """``points`` (N, 3) contact points (for the touch mask); ``groups``: the tactile
        optimiser's parameter groups; ``margin``: the bound margin (the views' field of view)."""
        cfg = guided.config
        self.guided, self.renderer, self.margin = guided, renderer, margin
        self.params = [p for grp in groups for p in grp["params"]]
        self.touches = cKDTree(points) if cfg.views.touch_mask[1] > 0 else None
        self.tracer: GridSDF | None = None
        self.calls = 0
        self.own_opt = None
        if cfg.lr_factor > 0:
            own = [{"params": grp["params"], "lr": grp["lr"]} for grp in groups]
            self.own_opt = torch.optim.AdamW(own, betas=betas, eps=1e-15, weight_decay=0.0,
                                            fused=True)

    def __call__(self, step: int, field: SDFField, bound: SceneBound, variance: Tensor,
                 tactile_opt: torch.optim.Optimizer, generator: torch.Generator
                 ) -> dict[str, Any]:
        """Add the (capped) SDS gradient of ``step`` to the tactile one in ``.grad``, or take
        its own AdamW step; returns the values to log."""
        cfg, params = self.guided.config, self.params
        views = cfg.views
        if views.trace_grid and self.calls % views.trace_every == 0:
            self.tracer = GridSDF.sample(field.sdf, bound, views.trace_grid)
        self.calls += 1

        def backward() -> Any:
            inv_s = inv_s_from_variance(variance, bound.radius)
            images = guidance_images(field, bound, inv_s, self.renderer, views, self.margin,
                                     generator, self.touches, self.tracer,
                                     self.guided.nearness())
            out = self.guided.backend(images, self.guided.prompt, step, generator)
            (cfg.weight * out.loss).backward()
            return out

        restrict = None
        if cfg.levels:
            def restrict(grads: list[Tensor]) -> None:
                coarse_only(grads, params, field, cfg.levels)
        split, out = guidance_gradient(params, backward, cfg.grad_ratio, restrict)
        scale = split.scale
        for p, a, b in zip(params, split.tactile, split.guidance, strict=True):
            p.grad = a + scale * b if self.own_opt is None else scale * b
        if self.own_opt is not None:  # the prior's own step, then the tactile one
            for grp_sds, grp in zip(self.own_opt.param_groups, tactile_opt.param_groups,
                                    strict=True):
                grp_sds["lr"] = grp["lr"] * cfg.lr_factor
            self.own_opt.step()
            for p, a in zip(params, split.tactile, strict=True):
                p.grad = a
        return {"sds": float(out.loss.detach()), "grad_tactile": split.n_tactile,
                "grad_sds": split.n_guidance, "sds_scale": scale, "t": out.t.tolist()}
