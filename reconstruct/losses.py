"""Tactile reconstruction losses: pure functions over tensors (stage 1, docs/methods.md).

Every function takes already-evaluated quantities (SDF values, gradients, rendered depths) and
returns a scalar tensor (a mean over its points; an empty input gives 0). Lengths may be in any
unit as long as a call is consistent; the stage-1 loop passes them in bound radii (the field's
unit cube), so weights carry over between objects of different size. SDF negative inside.

Each term is zero for the true signed distance field of a smooth object observed without
noise (as long as the bands stay thinner than the object's walls and its local feature size):

* :func:`sdf_target_loss`: ``sdf(x + e n) = e`` at observed surface points ``x`` with outward
  normal ``n`` and offsets ``e`` (``e = 0``: the surface itself);
* :func:`ray_band_loss`: along a tactile ray, a point at signed distance ``s`` from the observed
  surface (``s > 0`` towards the camera) has ``sign(sdf) = sign(s)`` and ``|sdf| <= |s|``;
* :func:`free_space_loss`: points in the sensor's own volume are outside (``sdf >= margin``);
* :func:`normal_l1_loss` / :func:`normal_cosine_loss`: unit ``grad(sdf)`` equals ``n``;
* :func:`eikonal_loss`: ``|grad(sdf)| = 1``;
* :func:`depth_l1_loss`: a rendered depth equals the observed one (volume rendering);
* :func:`normal_consistency_loss`: neighbouring faces of a mesh turn little (stage 2), zero
  only for a flat surface, so it is a smoothness prior, not a property of the true shape.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F  # noqa: N812 - the usual alias
from torch import Tensor

from tactbench.errors import TactbenchError

RESIDUAL_KINDS = ("l1", "l2")


def _mean(x: Tensor) -> Tensor:
    """Mean of ``x``; 0 (keeping the graph) for an empty tensor."""
    return x.mean() if x.numel() else x.sum()


def residual_penalty(residual: Tensor, kind: str = "l1") -> Tensor:
    """``|r|`` ("l1") or ``r^2`` ("l2") elementwise."""
    if kind == "l1":
        return residual.abs()
    if kind == "l2":
        return residual * residual
    raise TactbenchError(f"unknown residual kind {kind!r}; use one of: {', '.join(RESIDUAL_KINDS)}")


def sdf_target_loss(sdf: Tensor, target: Tensor, kind: str = "l1") -> Tensor:
    """Mean penalty of ``sdf - target`` (N,), e.g. sdf at ``x + e n`` against ``e``."""
    return _mean(residual_penalty(sdf - target, kind))


def ray_band_loss(sdf: Tensor, offset: Tensor, kind: str = "l1") -> Tensor:
    """Truncated SDF band along tactile rays, as bounds that the true SDF satisfies exactly.

    sdf (N,) at points ``x - s d`` on the ray through an observed surface point ``x`` (``d`` the
    unit ray direction, so ``s > 0`` lies between the sensor and the surface, ``s < 0`` behind
    it); offset (N,) = ``s``. The distance from the point to ``x`` is ``|s|``, so the true SDF
    obeys ``|sdf| <= |s|``; in front of the first hit it is outside (``sdf > 0``) and just
    behind it inside (``sdf < 0``, while ``|s|`` is below the wall thickness). The penalty is
    ``relu(|sdf| - |s|) + relu(-sign(s) sdf)``. Unlike the projective target ``sdf = s``
    (which over-estimates ``|sdf|`` on oblique rays) the true SDF is a minimiser.
    """
    over = F.relu(sdf.abs() - offset.abs())
    wrong_side = F.relu(-torch.sign(offset) * sdf)
    return _mean(residual_penalty(over + wrong_side, kind))


def free_space_loss(sdf: Tensor, margin: float | Tensor = 0.0, kind: str = "l1") -> Tensor:
    """Mean penalty of ``relu(margin - sdf)`` (N,): points known to be empty must be outside."""
    return _mean(residual_penalty(F.relu(margin - sdf), kind))


def normal_l1_loss(pred: Tensor, target: Tensor, normalize: bool = True) -> Tensor:
    """Mean over points of ``sum_i |n_i - t_i|`` (the L1 norm of the difference), (N,3) each.

    ``pred`` is normalised first (e.g. a raw SDF gradient) unless ``normalize`` is False.
    """
    p = F.normalize(pred, dim=-1, eps=1e-12) if normalize else pred
    return _mean((p - target).abs().sum(-1))


def normal_cosine_loss(pred: Tensor, target: Tensor) -> Tensor:
    """Mean ``1 - cos(pred, target)`` over points, (N,3) each (unit length not required)."""
    return _mean(1.0 - F.cosine_similarity(pred, target, dim=-1, eps=1e-12))


def eikonal_loss(grad: Tensor) -> Tensor:
    """Mean ``(|grad| - 1)^2`` over points; grad (N,3) of the SDF."""
    return _mean((grad.norm(dim=-1) - 1.0) ** 2)


def depth_l1_loss(pred: Tensor, target: Tensor, weight: Tensor | None = None) -> Tensor:
    """Mean ``|pred - target|`` (N,), or the ``weight``-weighted mean (weights >= 0)."""
    diff = (pred - target).abs()
    if weight is None:
        return _mean(diff)
    return (weight * diff).sum() / weight.sum().clamp(min=1e-12)


def normal_consistency_loss(face_normals: Tensor, pairs: Tensor) -> Tensor:
    """Mean ``1 - cos`` of the angle between the normals (F, 3) of the face pairs (E, 2) that
    share an edge (:func:`reconstruct.geometry.face_adjacency`)."""
    n = F.normalize(face_normals, dim=1, eps=1e-20)
    return _mean(1.0 - (n[pairs[:, 0]] * n[pairs[:, 1]]).sum(1))


def linear_ramp(
    step: int, start_step: int, end_step: int, start_value: float, end_value: float
) -> float:
    """Value at ``step`` going linearly from ``start_value`` (at and before ``start_step``) to
    ``end_value`` (at and after ``end_step``), threestudio's ``[start, v0, v1, end]`` form."""
    if end_step <= start_step:
        return float(end_value if step >= start_step else start_value)
    a = min(max((step - start_step) / (end_step - start_step), 0.0), 1.0)
    return float(start_value + (end_value - start_value) * a)
