"""Stage 1 of TouchAnything on the CPU: fit a hash-grid SDF to the touches (+ optional SDS).

``fit_stage1(obs, config, seed, guided, progress)`` returns a :class:`Stage1Fit`: the fitted
:class:`~reconstruct.geometry.SDFField`, its :class:`~reconstruct.geometry.SceneBound` (from the
contact points, never the ground truth) and a history of logged values. Per step:

1. a seeded tactile batch (:mod:`reconstruct.stage1.sampler`): contact rays, offsets along the
   normals, band points along the rays, free-space points in the sensors' volumes, plus uniform
   eikonal points in the bound cube;
2. the tactile loss ``sdf L_sdf + band L_band + free L_free + normal(step) L_normal
   + eikonal L_eik + depth L_depth [+ hull L_hull]`` (:mod:`reconstruct.stage1.tactile_loss`,
   weights :class:`~reconstruct.stage1.config.LossWeights`; lengths in bound radii);
3. on guided steps (``guided.config.guided(step)``, a backend other than ``none``): the SDS step
   (:mod:`reconstruct.stage1.sds_step`).

With ``init.kind = "hull"`` the field first fits the convex hull of the contact points
(:mod:`reconstruct.stage1.hull_init`). Every random draw comes from one generator seeded by
``seed``, so a fit is deterministic for a given seed and thread count.
"""

from __future__ import annotations

import time
from typing import Any, NamedTuple

import torch

from reconstruct.geometry import (
    SceneBound,
    SDFField,
    bound_from_points,
    uniform_in_bound,
)
from reconstruct.losses import linear_ramp
from reconstruct.methods.base import ProgressCallback
from reconstruct.observations import TactileObservations
from reconstruct.render import inv_s_from_variance
from reconstruct.stage1.config import Stage1Config
from reconstruct.stage1.hull_init import HullSDF, fit_hull, hull_for
from reconstruct.stage1.sampler import TactileData
from reconstruct.stage1.sds_step import Guided, SDSStep
from reconstruct.stage1.tactile_loss import tactile_losses


class Stage1Fit(NamedTuple):
    """The fitted field, its bound and the logged history (one dict per logged step)."""

    field: SDFField
    bound: SceneBound
    history: list[dict[str, Any]]


def make_field(obs: TactileObservations, config: Stage1Config, seed: int
               ) -> tuple[SDFField, SceneBound]:
    """The initial field (sphere bias) over the bound of the contact points."""
    bound = bound_from_points(obs.points, config.bound_margin)
    return SDFField(config.field, bound, seed=seed), bound


def make_optimiser(field: SDFField, variance: torch.Tensor, config: Stage1Config
                   ) -> tuple[torch.optim.AdamW, torch.optim.lr_scheduler.LambdaLR]:
    """AdamW over the grid, the MLP and the NeuS variance, with the exponential decay."""
    o = config.optimiser
    groups = field.param_groups(o.lr_grid, o.lr_net)
    groups.append({"params": [variance], "lr": o.lr_variance, "name": "variance"})
    opt = torch.optim.AdamW(groups, betas=o.betas, eps=1e-15, weight_decay=o.weight_decay,
                            fused=True)
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda s: o.lr_decay ** (s / max(o.steps - 1, 1)))
    return opt, sched


def step_terms(field: SDFField, data: TactileData, hull: HullSDF | None, variance: torch.Tensor,
               config: Stage1Config, g: torch.Generator) -> dict[str, torch.Tensor]:
    """The unweighted terms of one step, drawing its samples from ``g``."""
    sampler, weights = config.sampler, config.losses
    batch = data.sample(sampler, g)
    eik = uniform_in_bound(field.bound, sampler.eikonal_points, g)
    terms = tactile_losses(field, batch, eik, config, field.radius, variance, g)
    if hull is not None and weights.hull > 0:
        x = hull.sample(sampler.hull_points, field.bound, config.init.noise, g)
        terms["hull"] = hull.loss(field, x, weighted=True)
    return terms


def weighted_total(terms: dict[str, torch.Tensor], config: Stage1Config, step: int
                   ) -> torch.Tensor:
    """The weighted sum of ``terms`` at ``step`` (the normal weight ramps)."""
    w = config.losses
    weights = {"sdf": w.sdf, "band": w.band, "free": w.free, "eikonal": w.eikonal,
               "depth": w.depth, "hull": w.hull,
               "normal": linear_ramp(step, 0, w.normal_ramp_steps, *w.normal)}
    return sum(weights[k] * v for k, v in terms.items())


def fit_stage1(
    obs: TactileObservations,
    config: Stage1Config,
    seed: int,
    guided: Guided | None = None,
    progress: ProgressCallback | None = None,
) -> Stage1Fit:
    """Fit the stage-1 SDF to ``obs`` (module docstring). ``guided`` None, or with the
    ``none`` backend: tactile only (no renders)."""
    g = torch.Generator().manual_seed(int(seed))  # every random draw of the fit uses it
    field, bound = make_field(obs, config, seed)
    data = TactileData.from_observations(obs, config.sampler)
    history: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    hull = hull_for(obs.points, config.init, config.losses.hull, seed)
    if hull is not None and config.init.kind == "hull" and config.init.steps:
        loss = fit_hull(field, hull, config.init, config.optimiser, g)
        history.append({"step": -1, "hull_fit": loss, "seconds": time.perf_counter() - t0})
    variance = torch.nn.Parameter(torch.tensor(config.renderer.variance_init))
    opt, sched = make_optimiser(field, variance, config)
    sds = None
    if guided is not None and guided.takes_steps():
        sds = SDSStep(guided, obs.points, opt.param_groups, config.optimiser.betas,
                      config.renderer, config.bound_margin)
    steps = config.optimiser.steps
    for step in range(steps):
        field.set_step(step)
        terms = step_terms(field, data, hull, variance, config, g)
        total = weighted_total(terms, config, step)
        opt.zero_grad(set_to_none=True)
        total.backward()
        record = sds(step, field, bound, variance, opt, g) \
            if sds is not None and sds.guided.config.guided(step) else {}
        opt.step()
        sched.step()
        if step % config.log_every == 0 or step == steps - 1:
            record.update({k: float(v.detach()) for k, v in terms.items()})
            record.update(step=step, total=float(total.detach()), levels=field.encoding.active,
                          inv_s=float(inv_s_from_variance(variance.detach(), bound.radius)),
                          seconds=time.perf_counter() - t0)
            history.append(record)
            if progress is not None:
                progress(0.9 * (step + 1) / steps,
                         f"stage 1 step {step + 1}/{steps} loss {record['total']:.4g}")
    return Stage1Fit(field, bound, history)
