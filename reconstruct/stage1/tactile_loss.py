"""The tactile terms of stage 1 on one sampled batch (:mod:`reconstruct.losses` on the field).

Lengths are divided by the bound radius before any penalty, so the weights of
:class:`~reconstruct.stage1.config.LossWeights` do not depend on the object's size.
"""

from __future__ import annotations

import torch
from torch import Tensor

from reconstruct import losses
from reconstruct.geometry import SDFField
from reconstruct.render import Rays, inv_s_from_variance, render_rays
from reconstruct.stage1.config import Stage1Config
from reconstruct.stage1.sampler import TactileBatch


def tactile_losses(field: SDFField, batch: TactileBatch, eik_points: Tensor,
                   config: Stage1Config, radius: float, variance: Tensor | None,
                   generator: torch.Generator | None = None) -> dict[str, Tensor]:
    """The unweighted tactile terms of one batch (lengths in bound radii ``radius`` metres):
    sdf, band, free, normal, eikonal and, with ``sampler.render_rays``, depth (and the
    rendered normals in normal).

    ``field``: an SDF with ``sdf``, ``gradient`` and ``sdf_and_gradient`` (e.g. an
    :class:`~reconstruct.geometry.SDFField`); ``eik_points`` (M, 3) metres; ``variance``: the
    NeuS variance parameter (needed for the rendered terms).
    """
    sampler, kind = config.sampler, config.losses.kind
    r, nr = radius, sampler.normal_rays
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
    if sampler.render_rays and variance is not None:
        m = min(sampler.render_rays, len(batch.surface))
        far = batch.t_obs[:m] + sampler.free_depth
        rays = Rays(batch.origin[:m], batch.ray_dir[:m], batch.t_near[:m], far)
        ren = render_rays(field, rays, inv_s_from_variance(variance, r), config.renderer, r,
                          generator=generator)
        out["depth"] = losses.depth_l1_loss(ren["depth"] / r, batch.t_obs[:m] / r)
        out["normal"] = out["normal"] + losses.normal_l1_loss(ren["normal"], batch.normal[:m])
    return out
