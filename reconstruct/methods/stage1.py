"""Stage 1 of TouchAnything on the CPU: fit a hash-grid SDF to the touches (+ optional guidance).

``fit_stage1(obs, guidance, prompt, config, seed, progress)`` returns the fitted
:class:`~reconstruct.geometry.SDFField`, its :class:`~reconstruct.geometry.SceneBound` (from the
contact points, never the ground truth) and a history of logged loss values. Per step:

1. a seeded tactile batch (:mod:`reconstruct.methods.stage1_data`): contact rays, offsets along
   the normals, band points along the rays, free-space points in the sensors' volumes, plus
   uniform eikonal points in the bound cube;
2. tactile loss ``w_sdf L_sdf + w_band L_band + w_free L_free + w_normal(step) L_normal
   + w_eikonal L_eik + w_depth L_depth`` (:mod:`reconstruct.losses`; lengths in bound radii);
   ``L_depth`` and the rendered part of ``L_normal`` only when ``render_rays > 0``;
3. from ``warmup_steps`` on, with a guidance other than ``none``: ``views`` orbit cameras,
   ``render_normal_maps`` at ``render_size``, ``w_sds * guidance(images).loss``; the two
   gradients are computed separately and, with ``sds_grad_ratio > 0``, the SDS gradient is
   scaled down so that its norm is at most that fraction of the tactile gradient's norm.

``init="hull"`` first fits the field to the signed distance of the contact points' convex hull
(max of its face planes: exact inside, a lower bound outside) for ``init_steps`` steps: a shape
prior built from the touches only. Profiles: ``Stage1Config.profiles()`` (docs/methods.md).
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import torch
import trimesh
from scipy.spatial import cKDTree

from reconstruct import losses
from reconstruct.geometry import SceneBound, SDFField, bound_from_points, extract_mesh
from reconstruct.geometry import get_sdf_profile as _sdf_profile
from reconstruct.guidance import Guidance
from reconstruct.methods.base import ProgressCallback
from reconstruct.methods.hull_prior import HullPrior
from reconstruct.methods.stage1_data import TactileBatch, TactileData
from reconstruct.methods.stage1_guidance import guidance_images
from reconstruct.observations import TactileObservations
from reconstruct.render import (
    Rays,
    get_profile,
    inv_s_from_variance,
    render_rays,
)
from tactbench.errors import TactbenchError

THREADS_ENV = "TACTBENCH_TORCH_THREADS"
INITS = ("sphere", "hull")


@dataclass(frozen=True)
class Stage1Config:
    """Stage-1 settings (lengths in metres, weights on losses measured in bound radii).

    sdf_profile: ``reconstruct.geometry.SDF_PROFILES`` name; levels: None, or (start_level,
        update_start, update_every) replacing its hash-level unlocking schedule; log2_table:
        None, or the hash-table size replacing the profile's.
    render_profile: ``reconstruct.render.PROFILES`` name (rendered tactile rays, normal maps).
    bound_margin: ``bound_from_points`` margin around the contact points.
    steps: optimisation steps; warmup_steps: tactile-only steps before guidance starts.
    rays: contact rays per step (SDF terms); normal_rays: how many of them get a normal
        (finite differences); render_rays: contact rays volume-rendered for depth/normal L1
        (0: none); free_points: free-space points; eikonal_points: uniform points in the cube.
    band_in, band_out: depth of the SDF bands behind / in front of the observed surface;
    free_depth: the free segment starts this far behind the gel; free_clearance: it stops this
        far before the undeformed gel plane on pixels without contact.
    sdf_kind: "l1" or "l2" penalty of the SDF, band and free-space terms.
    w_sdf, w_band, w_free, w_eikonal, w_depth: loss weights; w_normal: (start, end) of the
        normal weight, ramped linearly over normal_ramp_steps from step 0.
    views, render_size, guidance_every: guidance renders (views of render_size^2 every
        guidance_every steps); w_sds: SDS weight; sds_grad_ratio: cap on |grad SDS| /
        |grad tactile| (0: no cap); sds_lr_factor: 0 (the SDS gradient joins the tactile one
        in the shared AdamW step) or > 0 (it gets its own AdamW state with learning rates
        sds_lr_factor x the tactile ones: Adam normalises each parameter's gradient, so on
        parameters only SDS reaches a norm cap alone does not bound the step; this does);
        guidance_normal_px: 0 (the field's own normals) or the finite-difference step of the
        guidance renders' normals in pixels at the nearest camera (0.5: central differences
        over one pixel, like the prior's 2x2-supersampled training renders; never finer than
        the field's own step); sds_touch_mask: (near, far) metres, SDS reaches surface pixels
        within near of a contact point with weight 0, rising to 1 at far ((0, 0): everywhere;
        stage1_guidance.py).
    init: "sphere" (the field's sphere bias) or "hull" (first fit the hull SDF for init_steps
        steps of init_points points); w_prior: weight of the hull prior during the fit, on
        prior_points points (uniform in the cube and within ~prior_noise of the hull), weighted
        0 within prior_near of a contact point rising to 1 at prior_far (hull_prior.py).
    lr_grid, lr_net, lr_variance, betas, weight_decay: AdamW (eps 1e-15); lr_decay: final
        learning-rate factor of an exponential decay over the steps (1: constant).
    resolution: marching-cubes resolution; log_every: history / progress interval;
    threads: torch threads inside the method (env TACTBENCH_TORCH_THREADS overrides; fixed so
        that ``--jobs N`` reproduces ``--jobs 1``).
    """

    sdf_profile: str = "cpu-fast"
    levels: tuple[int, int, int] | None = None
    log2_table: int | None = None
    render_profile: str = "cpu-fast"
    bound_margin: float = 1.5
    steps: int = 500
    warmup_steps: int = 500
    rays: int = 2048
    normal_rays: int = 512
    render_rays: int = 0
    free_points: int = 2048
    eikonal_points: int = 1024
    band_in: float = 1e-3
    band_out: float = 3e-3
    free_depth: float = 1e-2
    free_clearance: float = 1.5e-3
    sdf_kind: str = "l1"
    w_sdf: float = 10.0
    w_band: float = 10.0
    w_free: float = 10.0
    w_eikonal: float = 1.0
    w_depth: float = 0.0
    w_normal: tuple[float, float] = (0.1, 4.0)
    normal_ramp_steps: int = 600
    views: int = 4
    render_size: int = 64
    guidance_every: int = 1
    w_sds: float = 0.01
    sds_grad_ratio: float = 0.0
    sds_lr_factor: float = 0.0
    guidance_normal_px: float = 0.0
    sds_touch_mask: tuple[float, float] = (0.0, 0.0)
    init: str = "hull"
    init_steps: int = 200
    init_points: int = 4096
    w_prior: float = 0.0
    prior_points: int = 2048
    prior_near: float = 5e-3
    prior_far: float = 1.5e-2
    prior_noise: float = 5e-3
    lr_grid: float = 1e-2
    lr_net: float = 1e-3
    lr_variance: float = 1e-3
    betas: tuple[float, float] = (0.9, 0.99)
    weight_decay: float = 0.0
    lr_decay: float = 0.1
    resolution: int = 128
    log_every: int = 50
    threads: int = 1

    def __post_init__(self) -> None:
        checks = [
            (self.steps >= 1 and 0 <= self.warmup_steps, "steps >= 1 and warmup_steps >= 0"),
            (self.rays >= 1 and 0 <= self.normal_rays <= self.rays,
             "rays >= 1 and 0 <= normal_rays <= rays"),
            (min(self.render_rays, self.free_points, self.eikonal_points) >= 0,
             "render_rays, free_points, eikonal_points >= 0"),
            (min(self.band_in, self.band_out, self.free_clearance) >= 0 and self.free_depth > 0,
             "bands and clearances >= 0, free_depth > 0"),
            (self.sdf_kind in losses.RESIDUAL_KINDS, f"sdf_kind in {losses.RESIDUAL_KINDS}"),
            (self.init in INITS, f"init in {INITS}"),
            (self.views >= 1 and self.render_size >= 8 and self.guidance_every >= 1,
             "views >= 1, render_size >= 8, guidance_every >= 1"),
            (min(self.sds_grad_ratio, self.w_sds, self.sds_lr_factor,
                 self.guidance_normal_px) >= 0,
             "w_sds, sds_grad_ratio, sds_lr_factor, guidance_normal_px >= 0"),
            (0 <= self.sds_touch_mask[0] <= self.sds_touch_mask[1],
             "0 <= sds_touch_mask near <= far"),
            (0 < self.lr_decay <= 1, "lr_decay in (0, 1]"),
            (self.resolution >= 16 and self.threads >= 1, "resolution >= 16, threads >= 1"),
        ]
        for ok, msg in checks:
            if not ok:
                raise TactbenchError(f"bad stage-1 config: need {msg}; fix Stage1Config")

    @classmethod
    def profiles(cls) -> dict[str, Stage1Config]:
        """``cpu-fast`` (the defaults): CI / demo; ``paper``: the published stage-1 settings
        (sphere init, volume-rendered depth on 16384 rays, 7000 steps; docs/methods.md)."""
        paper = cls(
            sdf_profile="paper", log2_table=20, render_profile="paper", steps=7000,
            warmup_steps=1000, rays=16384, normal_rays=4096, render_rays=16384,
            free_points=16384, eikonal_points=4096, sdf_kind="l2", w_sdf=12000.0,
            w_band=12000.0, w_free=12000.0, w_eikonal=0.5, w_depth=20.0, w_normal=(0.1, 4.0),
            normal_ramp_steps=6000, views=8, render_size=64, w_sds=0.01, init="sphere",
            init_steps=0, lr_decay=1.0, resolution=256, log_every=100,
        )
        return {"cpu-fast": cls(), "paper": paper}

    @classmethod
    def profile(cls, name: str) -> Stage1Config:
        found = cls.profiles()
        if name not in found:
            raise TactbenchError(f"unknown stage-1 profile {name!r}; use one of {', '.join(found)}")
        return found[name]


@contextlib.contextmanager
def torch_threads(config_threads: int) -> Iterator[int]:
    """Run with ``$TACTBENCH_TORCH_THREADS`` (if set) or ``config_threads`` torch threads;
    restores the previous count afterwards. Yields the count used."""
    env = os.environ.get(THREADS_ENV, "").strip()
    n = int(env) if env.isdigit() and int(env) > 0 else int(config_threads)
    old = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield n
    finally:
        torch.set_num_threads(old)


def make_field(obs: TactileObservations, config: Stage1Config, seed: int
               ) -> tuple[SDFField, SceneBound]:
    """The initial field over the touches' bound (sphere bias), with the configured grid."""
    bound = bound_from_points(obs.points, config.bound_margin)
    sdf_cfg = _sdf_profile(config.sdf_profile)
    grid = sdf_cfg.grid
    if config.levels is not None:
        start, upd_start, every = config.levels
        grid = dataclasses.replace(grid, start_level=start, update_start=upd_start,
                                   update_every=every)
    if config.log2_table is not None:
        grid = dataclasses.replace(grid, log2_table=config.log2_table)
    sdf_cfg = dataclasses.replace(sdf_cfg, grid=grid)
    return SDFField(sdf_cfg, bound, seed=seed), bound


def _uniform_in_cube(bound: SceneBound, n: int, g: torch.Generator) -> torch.Tensor:
    c = torch.tensor(bound.centre.tolist(), dtype=torch.float32)
    return c + (torch.rand(n, 3, generator=g) * 2 - 1) * bound.radius


def _fit_hull(field: SDFField, prior: HullPrior, bound: SceneBound, config: Stage1Config,
              g: torch.Generator) -> float:
    """``init_steps`` of L1 between the field and the hull SDF (bound radii); final loss."""
    opt = torch.optim.Adam(field.param_groups(config.lr_grid, config.lr_net), eps=1e-15)
    loss = torch.zeros(())
    for _ in range(config.init_steps):
        x = prior.sample(config.init_points, bound, config.prior_noise, g)
        loss = (field.sdf(x) - prior.sdf(x)).abs().mean() / bound.radius
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    return float(loss.detach())


def tactile_losses(field: SDFField, batch: TactileBatch, eik_points: torch.Tensor,
                   config: Stage1Config, radius: float, variance: torch.Tensor | None,
                   generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
    """The unweighted tactile terms of one batch (lengths in bound radii): sdf, band, free,
    normal, eikonal and, with ``render_rays``, depth (and the rendered normals in normal)."""
    r, kind, nr = radius, config.sdf_kind, config.normal_rays
    parts = [batch.surface[nr:], batch.offset_points, batch.band_points, batch.free_points]
    sizes = [len(p) for p in parts]
    vals = field.sdf(torch.cat(parts)) if sum(sizes) else torch.zeros(0)
    s_surf, s_off, s_band, s_free = torch.split(vals, sizes)
    grads = [field.gradient(eik_points)] if len(eik_points) else []
    if nr:
        s_n, g_n = field.sdf_and_gradient(batch.surface[:nr])
        s_surf = torch.cat([s_n, s_surf])
        grads.append(g_n)
    sdf_pred = torch.cat([s_surf, s_off]) / r
    sdf_target = torch.cat([torch.zeros_like(s_surf), batch.offset]) / r
    out = {
        "sdf": losses.sdf_target_loss(sdf_pred, sdf_target, kind),
        "band": losses.ray_band_loss(s_band / r, batch.band_offset / r, kind),
        "free": losses.free_space_loss(s_free / r, 0.0, kind),
        "normal": losses.normal_l1_loss(g_n, batch.normal[:nr]) if nr else vals.sum() * 0,
        "eikonal": losses.eikonal_loss(torch.cat(grads)) if grads else vals.sum() * 0,
    }
    if config.render_rays and variance is not None:
        m = min(config.render_rays, len(batch.surface))
        far = batch.t_obs[:m] + config.free_depth
        rays = Rays(batch.origin[:m], batch.ray_dir[:m], batch.t_near[:m], far)
        ren = render_rays(field, rays, inv_s_from_variance(variance, r),
                          get_profile(config.render_profile), r, generator=generator)
        out["depth"] = losses.depth_l1_loss(ren["depth"] / r, batch.t_obs[:m] / r)
        out["normal"] = out["normal"] + losses.normal_l1_loss(ren["normal"], batch.normal[:m])
    return out


def _grads(params: list[torch.Tensor]) -> list[torch.Tensor]:
    return [p.grad.detach().clone() if p.grad is not None else torch.zeros_like(p)
            for p in params]


def _norm(gs: list[torch.Tensor]) -> float:
    return math.sqrt(sum(float((g * g).sum()) for g in gs))


def fit_stage1(
    obs: TactileObservations,
    guidance: Guidance | None,
    prompt: str,
    config: Stage1Config,
    seed: int,
    progress: ProgressCallback | None = None,
) -> tuple[SDFField, SceneBound, list[dict[str, Any]]]:
    """Fit the stage-1 SDF to ``obs`` (module docstring); deterministic for a given seed
    and thread count. ``guidance`` None or ``name == "none"``: tactile only (no renders)."""
    g = torch.Generator().manual_seed(int(seed))  # every random draw of the fit uses it
    field, bound = make_field(obs, config, seed)
    data = TactileData.from_observations(obs, config.band_out, config.free_depth,
                                         config.free_clearance)
    r = bound.radius
    history: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    prior = None
    if (config.init == "hull" and config.init_steps) or config.w_prior > 0:
        prior = HullPrior.from_points(obs.points, seed, config.prior_near, config.prior_far)
    if prior is not None and config.init == "hull" and config.init_steps:
        loss = _fit_hull(field, prior, bound, config, g)
        history.append({"step": -1, "hull_fit": loss, "seconds": time.perf_counter() - t0})
    variance = torch.nn.Parameter(torch.tensor(get_profile(config.render_profile).variance_init))
    groups = field.param_groups(config.lr_grid, config.lr_net)
    groups.append({"params": [variance], "lr": config.lr_variance, "name": "variance"})
    opt = torch.optim.AdamW(groups, betas=config.betas, eps=1e-15,
                            weight_decay=config.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda s: config.lr_decay ** (s / max(config.steps - 1, 1)))
    params = [p for grp in groups for p in grp["params"]]
    opt_sds = None
    if config.sds_lr_factor > 0:
        opt_sds = torch.optim.AdamW([dict(grp) for grp in groups], betas=config.betas,
                                    eps=1e-15, weight_decay=0.0)
    use_guidance = guidance is not None and getattr(guidance, "name", "") != "none"
    touches = cKDTree(obs.points) if use_guidance and config.sds_touch_mask[1] > 0 else None
    neus = get_profile(config.render_profile)
    weights = {"sdf": config.w_sdf, "band": config.w_band, "free": config.w_free,
               "eikonal": config.w_eikonal, "depth": config.w_depth, "prior": config.w_prior}
    for step in range(config.steps):
        field.set_step(step)
        batch = data.sample(config.rays, config.free_points, config.band_in, config.band_out, g)
        eik = _uniform_in_cube(bound, config.eikonal_points, g)
        terms = tactile_losses(field, batch, eik, config, r, variance, g)
        if prior is not None and config.w_prior > 0:
            x = prior.sample(config.prior_points, bound, config.prior_noise, g)
            w = prior.weight(x)
            terms["prior"] = (w * (field.sdf(x) - prior.sdf(x)).abs()).mean() / r
        weights["normal"] = losses.linear_ramp(step, 0, config.normal_ramp_steps,
                                               *config.w_normal)
        total = sum(weights[k] * v for k, v in terms.items())
        opt.zero_grad(set_to_none=True)
        total.backward()
        record: dict[str, Any] = {}
        guided = (use_guidance and step >= config.warmup_steps
                  and (step - config.warmup_steps) % config.guidance_every == 0)
        if guided:
            g_tac = _grads(params)
            opt.zero_grad(set_to_none=True)
            images = guidance_images(field, bound, inv_s_from_variance(variance, r), neus,
                                     config, g, touches)
            out = guidance(images, prompt, step, g)  # type: ignore[misc]
            (config.w_sds * out.loss).backward()
            g_sds = _grads(params)
            n_tac, n_sds = _norm(g_tac), _norm(g_sds)
            scale = 1.0
            if config.sds_grad_ratio > 0 and n_sds > config.sds_grad_ratio * n_tac:
                scale = config.sds_grad_ratio * n_tac / n_sds
            for p, a, b in zip(params, g_tac, g_sds, strict=True):
                p.grad = a + scale * b if opt_sds is None else scale * b
            if opt_sds is not None:  # the prior's own step, then the tactile one below
                for grp_sds, grp in zip(opt_sds.param_groups, opt.param_groups, strict=True):
                    grp_sds["lr"] = grp["lr"] * config.sds_lr_factor
                opt_sds.step()
                for p, a in zip(params, g_tac, strict=True):
                    p.grad = a
            record = {"sds": float(out.loss.detach()), "grad_tactile": n_tac, "grad_sds": n_sds,
                      "sds_scale": scale, "t": out.t.tolist()}
        opt.step()
        sched.step()
        if step % config.log_every == 0 or step == config.steps - 1:
            record.update({k: float(v.detach()) for k, v in terms.items()})
            record.update(step=step, total=float(total.detach()), levels=field.encoding.active,
                          inv_s=float(inv_s_from_variance(variance.detach(), r)),
                          seconds=time.perf_counter() - t0)
            history.append(record)
            if progress is not None:
                progress(0.9 * (step + 1) / config.steps,
                         f"stage 1 step {step + 1}/{config.steps} loss {record['total']:.4g}")
    return field, bound, history


def extract_stage1(field: SDFField, bound: SceneBound, config: Stage1Config) -> trimesh.Trimesh:
    """The largest connected zero-level surface of the field (marching cubes), world metres."""
    return extract_mesh(field.sdf, bound, config.resolution, largest_only=True)
