"""What stage 1 shows the guidance: orbit views of the field, normals and a touch mask.

``guidance_images(field, bound, inv_s, neus, config, generator, touches)`` draws
``config.views`` orbit cameras and renders (B, 3, S, S) normal maps in [0, 1] for the prior.
Two optional settings (off by default; measured in docs/prior.md):

* ``guidance_normal_px``: normals by finite differences over about a pixel
  (:class:`~reconstruct.geometry.SmoothedNormals`), as the prior's 2x2-supersampled training
  renders average them, instead of the hash grid's cell-scale ripples;
* ``sds_touch_mask = (near, far)``: the SDS gradient reaches a pixel with weight 0 where its
  surface point lies within ``near`` metres of a contact point, rising linearly to 1 at
  ``far`` (background pixels: 1). The prior still sees the whole image; it only stops pushing
  on surface that the touches measured, so it completes what they did not.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from scipy.spatial import cKDTree
from torch import Tensor

from reconstruct.geometry import SceneBound, SDFField, SmoothedNormals
from reconstruct.render import (
    NeuSConfig,
    SDFLike,
    encode_normal_map,
    object_fov,
    orbit_cameras,
    pinhole_rays,
    pixel_footprint,
    render_pinhole,
)


def guidance_view(field: SDFField, fov_deg: float, render_size: int, normal_px: float
                  ) -> SDFLike:
    """``field`` with normals over ``normal_px`` pixels at the nearest orbit camera (2.5 bound
    radii), never finer than its own step; ``normal_px <= 0``: the field itself."""
    if normal_px <= 0:
        return field
    px = pixel_footprint(fov_deg, render_size, distance=2.5)
    return SmoothedNormals(field, max(field.fd_eps, normal_px * px))


def touch_weight(points: np.ndarray, surface: np.ndarray, tree: cKDTree, near: float,
                 far: float) -> np.ndarray:
    """(N,) weights in [0, 1]: 0 within ``near`` metres of a contact point (``tree``), 1 beyond
    ``far``, linear between; 1 where ``surface`` (N,) bool is False. points (N, 3) metres."""
    w = np.ones(len(points))
    if surface.any():
        d, _ = tree.query(points[surface], k=1)
        w[surface] = np.clip((d - near) / max(far - near, 1e-12), 0.0, 1.0)
    return w


def guidance_images(field: SDFField, bound: SceneBound, inv_s: Tensor, neus: NeuSConfig,
                    config: Any, generator: torch.Generator,
                    touches: cKDTree | None = None) -> Tensor:
    """(views, 3, S, S) normal maps of ``field`` for the guidance (module docstring).

    ``config``: a Stage1Config (views, render_size, bound_margin, guidance_normal_px,
    sds_touch_mask); ``touches``: a KD-tree of the contact points (needed for the mask).
    """
    fov = object_fov(config.bound_margin)
    cams, k = orbit_cameras(bound, config.views, generator, size=config.render_size,
                            fov_deg=fov)
    view = guidance_view(field, fov, config.render_size, config.guidance_normal_px)
    s = config.render_size
    out = render_pinhole(view, cams, k, s, s, inv_s, neus, bound, generator)
    images = encode_normal_map(out["normal_cam"], out["opacity"], neus.normalize_normals)
    near, far = config.sds_touch_mask
    if touches is None or far <= 0:
        return images
    rays = pinhole_rays(k, cams, s, s)  # the rendered pixels, row-major per camera
    opacity = out["opacity"].detach().reshape(-1)
    t = out["depth"].detach().reshape(-1) / opacity.clamp(min=1e-6)  # expected hit distance
    pts = (rays.origins + t[:, None] * rays.directions).double().numpy()
    w = touch_weight(pts, opacity.numpy() > 0.5, touches, near, far)
    w = torch.as_tensor(w, dtype=images.dtype).reshape(len(cams), 1, s, s)
    return w * images + (1.0 - w) * images.detach()
