"""The guided-view renderer: orbit views of the field as normal maps, what SDS sees.

``guidance_images(field, bound, inv_s, renderer, views, margin, generator, touches)`` draws
``views.count`` orbit cameras and renders (B, 3, S, S) normal maps in [0, 1] for the prior.
Two optional settings of :class:`~reconstruct.guidance.ViewConfig` (off by default; measured
in docs/prior.md):

* ``normal_px``: normals by finite differences over about a pixel
  (:class:`~reconstruct.geometry.SmoothedNormals`), as the prior's 2x2-supersampled training
  renders average them, instead of the hash grid's cell-scale ripples;
* ``touch_mask = (near, far)``: the SDS gradient reaches a pixel with weight 0 where its
  surface point lies within ``near`` metres of a contact point, rising linearly to 1 at
  ``far`` (background pixels: 1). The prior still sees the whole image; it only stops pushing
  on surface that the touches measured, so it completes what they did not.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial import cKDTree
from torch import Tensor

from reconstruct.geometry import SceneBound, SDFField, SmoothedNormals
from reconstruct.guidance import ViewConfig
from reconstruct.render import (
    NeuSConfig,
    SDFLike,
    encode_views,
    object_fov,
    orbit_cameras,
    pinhole_rays,
    pixel_footprint,
    render_pinhole,
)
from reconstruct.stage1.near_touches import touch_weight


def guidance_view(field: SDFField, fov_deg: float, render_size: int, normal_px: float
                  ) -> SDFLike:
    """``field`` with normals over ``normal_px`` pixels at the nearest orbit camera (2.5 bound
    radii), never finer than its own step; ``normal_px <= 0``: the field itself."""
    if normal_px <= 0:
        return field
    px = pixel_footprint(fov_deg, render_size, distance=2.5)
    return SmoothedNormals(field, max(field.fd_eps, normal_px * px))


def guidance_images(field: SDFField, bound: SceneBound, inv_s: Tensor, renderer: NeuSConfig,
                    views: ViewConfig, margin: float, generator: torch.Generator,
                    touches: cKDTree | None = None, tracer: SDFLike | None = None,
                    nearness: bool = False) -> Tensor:
    """(views.count, 3, S, S) normal maps of ``field`` for the guidance (module docstring);
    (views.count, 4, S, S) with ``nearness``.

    ``margin``: the bound's margin around the contact points (sets the field of view);
    ``touches``: a KD-tree of the contact points (needed for the touch mask); ``tracer``: what
    the sphere tracing reads (e.g. a :class:`~reconstruct.geometry.GridSDF` of ``field``);
    ``nearness``: a fourth channel, the nearness map (``encode_nearness``), for a prior that
    sees depth (the touch mask applies to it too).
    """
    fov = object_fov(margin)
    s = views.size
    cams, k = orbit_cameras(bound, views.count, generator, size=s, fov_deg=fov)
    view = guidance_view(field, fov, s, views.normal_px)
    out = render_pinhole(view, cams, k, s, s, inv_s, renderer, bound, generator, tracer)
    images = encode_views(out["normal_cam"], out["opacity"], out["depth"], cams, bound,
                          renderer.normalize_normals, nearness)
    near, far = views.touch_mask
    if touches is None or far <= 0:
        return images
    rays = pinhole_rays(k, cams, s, s)  # the rendered pixels, row-major per camera
    opacity = out["opacity"].detach().reshape(-1)
    t = out["depth"].detach().reshape(-1) / opacity.clamp(min=1e-6)  # expected hit distance
    pts = (rays.origins + t[:, None] * rays.directions).double().numpy()
    surface = opacity.numpy() > 0.5
    w = np.ones(len(pts))
    if surface.any():
        w[surface] = touch_weight(touches, pts[surface], near, far)
    w = torch.as_tensor(w, dtype=images.dtype).reshape(len(cams), 1, s, s)
    return w * images + (1.0 - w) * images.detach()
