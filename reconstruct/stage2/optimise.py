"""Stage 2 of TouchAnything on the CPU: DMTet refinement of the stage-1 surface.

``refine(obs, sdf_fn, bound, config, seed, guided, margin, progress)``:

1. the stage-1 SDF is sampled on the vertices of a cube grid over the bound cube
   (``config.resolution`` cubes per axis) and the cubes within ``config.band`` cells of its
   ``config.level`` set are split into tetrahedra (:mod:`reconstruct.geometry.tet_grid`);
2. the parameters are one SDF value (bound radii) and one offset (at most ``config.deform``
   cells, through tanh) per grid vertex;
3. each step extracts the surface by differentiable marching tetrahedra, rasterises it
   through the touches' virtual cameras (:mod:`reconstruct.render.rasterise`), takes the
   weighted stage-2 terms (:mod:`reconstruct.stage2.tactile_loss`; with ``weights.anchor > 0``
   also the anchor of the SDF values away from the touches to stage 1's) and, with guidance, the SDS
   loss of rasterised orbit normal maps, its gradient capped against the tactile one as in
   stage 1; then one Adam step.

The result is the final marching-tets surface (its largest connected part, or every part above
``keep_parts`` of it), world metres.
Every random draw comes from one generator seeded by ``seed``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from functools import partial
from typing import Any

import numpy as np
import torch
import trimesh
from scipy.spatial import cKDTree
from torch import Tensor

from reconstruct.geometry import SceneBound, band_tet_grid, marching_tets, sample_grid_near
from reconstruct.geometry.extract import keep_components
from reconstruct.methods.base import ProgressCallback
from reconstruct.observations import TactileObservations
from reconstruct.stage1.near_touches import touch_weight
from reconstruct.stage1.sds_step import Guided, guidance_gradient
from reconstruct.stage2.config import Stage2Config
from reconstruct.stage2.guided_views import mesh_normal_maps
from reconstruct.stage2.tactile_loss import stage2_terms
from reconstruct.stage2.touch_rays import RayBatch, TouchRays
from tactbench.errors import TactbenchError


class DMTet(torch.nn.Module):
    """Per-vertex SDF values (bound radii) and bounded offsets of a tetrahedral grid."""

    def __init__(self, sdf_fn: Any, bound: SceneBound, config: Stage2Config,
                 points: np.ndarray | None = None) -> None:
        """``points``: (N, 3) contact points, metres (for the anchor term; None: no anchor)."""
        super().__init__()
        r = float(bound.radius)
        cell = 2.0 * r / config.resolution  # exact wherever a kept cell can reach
        values = sample_grid_near(sdf_fn, bound, config.resolution + 1, config.level * r,
                                  margin=(config.band + 3.0 * math.sqrt(3.0)) * cell)
        values = values - config.level * r
        grid = band_tet_grid(values, bound, config.band)
        self.register_buffer("rest", torch.as_tensor(grid.vertices, dtype=torch.float64))
        self.register_buffer("tets", torch.as_tensor(grid.tets))
        self.max_offset = config.deform * grid.cell
        flat = torch.as_tensor(values.reshape(-1)[grid.grid_index], dtype=torch.float64)
        self.sdf = torch.nn.Parameter(flat / r)
        self.offset = torch.nn.Parameter(torch.zeros_like(self.rest))
        self.anchor = None
        if points is not None and config.weights.anchor > 0:
            w = touch_weight(cKDTree(points), grid.vertices, *config.anchor_range)
            self.anchor = (self.sdf.detach().clone(), torch.as_tensor(w))

    def anchor_loss(self) -> Tensor:
        """Mean over grid vertices of ``w |sdf - sdf_stage1|`` (w: 0 at the touches, 1 far)."""
        start, w = self.anchor
        return (w * (self.sdf - start).abs()).mean()

    def positions(self) -> Tensor:
        """(V, 3) deformed vertex positions, metres."""
        return self.rest + self.max_offset * torch.tanh(self.offset)

    def surface(self) -> tuple[Tensor, Tensor]:
        """The current surface: vertices (N, 3) metres, faces (F, 3)."""
        surf = marching_tets(self.positions(), self.sdf, self.tets)
        return surf.verts, surf.faces


def tactile_total(terms: dict[str, Tensor], config: Stage2Config) -> Tensor:
    """The weighted sum of the stage-2 terms (:class:`Stage2Weights`)."""
    weights = dataclasses.asdict(config.weights)  # one weight per term, by name
    return sum(weights[k] * v for k, v in terms.items())


def make_optimiser(model: DMTet, config: Stage2Config) -> torch.optim.Adam:
    """Adam over the SDF values and the offsets, each with its learning rate."""
    return torch.optim.Adam([{"params": [model.sdf], "lr": config.lr_sdf},
                             {"params": [model.offset], "lr": config.lr_deform}], eps=1e-15)


def take_step(model: DMTet, opt: torch.optim.Optimizer, batch: tuple[RayBatch, RayBatch],
              config: Stage2Config, radius: float, sds: Any = None) -> dict[str, Any]:
    """One refinement step on the sampled (contact, free) rays; ``sds(verts, faces)`` adds
    the guidance gradient and returns what to log. Returns the step's terms and logs."""
    verts, faces = model.surface()
    if len(faces) == 0:
        raise TactbenchError("stage 2 lost the surface (every SDF value has one sign); "
                             "lower stage2.lr_sdf or run with --set stage2.steps=0")
    terms, log = stage2_terms(verts, faces, *batch, radius)
    if model.anchor is not None:
        terms["anchor"] = model.anchor_loss()
    total = tactile_total(terms, config)
    opt.zero_grad(set_to_none=True)
    total.backward(retain_graph=sds is not None)  # SDS renders the same surface
    if sds is not None:
        log.update(sds(verts, faces))
    opt.step()
    log.update({k: float(v.detach()) for k, v in terms.items()})
    log.update(total=float(total.detach()), faces=len(faces))
    return log


def _sds(model: DMTet, verts: Tensor, faces: Tensor, guided: Guided, bound: SceneBound,
         margin: float, config: Stage2Config, step: int, g: torch.Generator
         ) -> dict[str, float]:
    """Add the capped SDS gradient of the current mesh to the tactile one in ``.grad``."""
    params = list(model.parameters())

    def backward() -> Any:
        images = mesh_normal_maps(verts, faces, bound, margin, config.views, config.view_size,
                                  g, guided.nearness())
        out = guided.backend(images, guided.prompt, step, g)
        (config.weights.sds * out.loss).backward()
        return out

    split, out = guidance_gradient(params, backward, config.grad_ratio)
    for p, a, b in zip(params, split.tactile, split.guidance, strict=True):
        p.grad = a + split.scale * b
    return {"sds": float(out.loss.detach()), "sds_scale": split.scale}


def refine(obs: TactileObservations, sdf_fn: Any, bound: SceneBound, config: Stage2Config,
           seed: int, guided: Guided | None = None, margin: float = 1.5,
           progress: ProgressCallback | None = None) -> tuple[trimesh.Trimesh, dict[str, Any]]:
    """The stage-2 mesh (world metres) and its record (timings, history); module docstring.

    sdf_fn: the stage-1 SDF, (M, 3) float32 world metres -> (M,) metres; margin: the bound's
    margin around the contact points (the guided views' field of view)."""
    t0 = time.perf_counter()
    g = torch.Generator().manual_seed(int(seed))
    model = DMTet(sdf_fn, bound, config, obs.points)
    rays = TouchRays.from_observations(obs, config.free_clearance, config.ray_start)
    opt = make_optimiser(model, config)
    use_sds = guided is not None and guided.takes_steps() and config.views > 0
    history: list[dict[str, Any]] = []
    t_init = time.perf_counter() - t0
    for step in range(config.steps):
        batch = rays.sample(config.contact_rays, config.free_rays, config.touches, g)
        sds = partial(_sds, model, guided=guided, bound=bound, margin=margin, config=config,
                      step=step, g=g) if use_sds else None
        log = take_step(model, opt, batch, config, float(bound.radius), sds)
        if step % config.log_every == 0 or step == config.steps - 1:
            history.append({**log, "step": step, "seconds": time.perf_counter() - t0})
            if progress is not None:
                progress((step + 1) / config.steps,
                         f"stage 2 step {step + 1}/{config.steps} loss {log['total']:.4g}")
    with torch.no_grad():
        verts, faces = model.surface()
    mesh = trimesh.Trimesh(verts.numpy(), faces.numpy(), process=False)
    mesh = keep_components(mesh, config.keep_parts)
    record = {"seconds": round(time.perf_counter() - t0, 2), "seconds_init": round(t_init, 2),
              "tets": len(model.tets), "vertices": len(model.rest), "steps": config.steps,
              "history": history}
    return mesh, record
