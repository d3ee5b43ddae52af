"""NeuS volume rendering of depth, normals and opacity along rays, sampled where the surface is.

Per ray (CPU-aware sampling):
1. Sphere tracing without gradients from ``near`` (step = ``trace_step * sdf``, clamped to
   ``trace_max_step``; negative steps walk back out of an overshoot) for ``trace_iters``
   iterations. A ray hits where ``|sdf| <= hit_tol`` (or it ends up inside); otherwise it
   remembers its closest approach (the traced point of smallest sdf).
2. Rays whose smallest traced sdf exceeds the band half-width ``h`` get no samples (opacity 0,
   depth 0, normal 0). The others get ``band_samples`` sections between ``band_samples + 1``
   stratified points in ``[c - h, c + band_behind * h]`` (clipped to [near, far]) around
   the hit or closest approach ``c``; interior points are jittered within their strata when
   a generator is given (training) and evenly spaced otherwise (evaluation).
   ``h = band_sharpness / s`` clamped to ``[band_min, band_max] * radius``: wide while the
   surface is blurry (small s), narrow but never thinner than the tracing error once sharp.
3. With gradients: the sdf at the section endpoints and the NeuS discrete opacity
   ``alpha_i = clamp((Phi(s f_i) - Phi(s f_{i+1})) / Phi(s f_i), 0, 1)``,
   ``Phi = sigmoid``, evaluated as ``1 - exp(min(logPhi(s f_{i+1}) - logPhi(s f_i), 0))``
   (no 0/0), weights ``w_i = alpha_i prod_{j<i} (1 - alpha_j)``.
   Each section is represented by the mean of its weight assuming the sdf is linear
   across it (``_section_fraction``: the zero crossing for a sharp surface, the midpoint
   where a section carries no weight), with the normal interpolated there, so depth is
   sub-sample accurate at any s and d(depth)/d(sdf) flows directly, not only through w.
   ``s * sdf`` is clamped to +-30 inside the sigmoids (saturated there anyway), which keeps
   denormal numbers, slow on CPUs, out of the backward pass.
4. Normals (``NeuSConfig.normals``): "composite" evaluates ``sdf_and_normal`` at every
   sample and composites the normals interpolated to the section points (NeuS); "surface"
   evaluates one normal per ray at its expected surface point ``sum w t / opacity`` and
   returns it times the opacity; the point is not detached, so (as with "composite") the
   gradient of a normal includes the motion of the surface along the ray.

Units: sdf in metres, ``s`` (``inv_s``) in 1/metres: NeuS's unit-scene ``exp(10 variance)``
divided by the bound radius (``inv_s_from_variance``). Outputs are composited over 0
(depth, normal); the normal-map encoding is in ``views.py``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import torch
import torch.nn.functional as F  # noqa: N812 - the usual alias
from torch import Tensor

from reconstruct.render.rays import Rays
from tactbench.errors import TactbenchError, named


class SDFLike(Protocol):
    """What the renderer needs from a signed distance field (world metres, negative inside)."""

    def sdf(self, x: Tensor) -> Tensor:
        """(N,3) points -> (N,) signed distances."""
        ...

    def sdf_and_normal(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """(N,3) points -> ((N,) sdf, (N,3) unit outward normals), both differentiable."""
        ...


RENDER_NORMALS = ("composite", "surface")
_U_MAX = 30.0  # |s * sdf| beyond which sigmoid is saturated (clamped: no denormal gradients)


@dataclass(frozen=True)
class NeuSConfig:
    """Sampling and rendering settings (lengths in multiples of the scene-bound radius).

    trace_iters: sphere-tracing iterations (no gradients).
    trace_step: relaxation of each tracing step (step = trace_step * sdf).
    trace_max_step: longest tracing step, in bound radii.
    hit_tol: |sdf| that counts as a hit, in bound radii (the band, at least band_min wide,
        absorbs the rest; t_surface is refined from the band samples).
    band_samples: sections per ray in the band (band_samples + 1 field evaluations).
    band_sharpness: band half-width = band_sharpness / s (Phi(band_sharpness) ~ 1) ...
    band_min, band_max: ... clamped to this range, in bound radii.
    band_behind: the band reaches band_behind * half-width past the hit (oblique rays need
        longer to turn opaque: s * sdf falls by only s * cos(angle) per metre).
    variance_init: initial value of the caller's learnable NeuS variance (s = exp(10 variance)
        / radius via inv_s_from_variance; 0.3 -> 20 / radius). The renderer does not read it.
    normalize_normals: normal maps encode the unit composited normal (as threestudio);
        False encodes the weight-composited sample normals as they are.
    normals: "composite" (NeuS: a normal at every sample, weight-composited) or "surface"
        (sdf only at the samples, one normal per ray at its expected surface point, times
        the opacity; ~(band_samples + 1)x fewer normal evaluations, e.g. finite differences).
    """

    trace_iters: int = 32
    trace_step: float = 0.9
    trace_max_step: float = 0.25
    hit_tol: float = 1e-3
    band_samples: int = 24
    band_sharpness: float = 8.0
    band_min: float = 0.02
    band_max: float = 0.3
    band_behind: float = 2.0
    variance_init: float = 0.3
    normalize_normals: bool = True
    normals: str = "composite"

    def __post_init__(self) -> None:
        if self.trace_iters < 1 or self.band_samples < 1:
            raise TactbenchError(
                "NeuSConfig needs trace_iters >= 1 and band_samples >= 1; raise them"
            )
        if not 0.0 < self.trace_step <= 1.0:
            raise TactbenchError(f"trace_step must be in (0, 1], got {self.trace_step}")
        if not 0.0 < self.band_min <= self.band_max:
            raise TactbenchError(
                f"band widths must satisfy 0 < band_min <= band_max, got "
                f"{self.band_min}, {self.band_max}"
            )
        if self.normals not in RENDER_NORMALS:
            raise TactbenchError(
                f"unknown normals mode {self.normals!r}; choose one of: {', '.join(RENDER_NORMALS)}"
            )
        if min(self.trace_max_step, self.hit_tol, self.band_sharpness, self.band_behind) <= 0:
            raise TactbenchError(
                "trace_max_step, hit_tol, band_sharpness and band_behind must be > 0"
            )


# "paper": the published renderer took 512 samples spread over the whole bound; a band of
# +-(8/s) with 64 sections is denser than that wherever the weights are non-zero.
PROFILES: dict[str, NeuSConfig] = {
    "paper": NeuSConfig(trace_iters=64, band_samples=64),
    "cpu-fast": NeuSConfig(trace_iters=24, band_samples=16, normals="surface"),
}


def get_profile(name: str) -> NeuSConfig:
    """The named NeuSConfig profile ("paper" or "cpu-fast")."""
    return named(PROFILES, name, "NeuS profile")


def inv_s_from_variance(variance: Tensor, radius: float) -> Tensor:
    """NeuS sharpness in 1/metres: exp(10 variance) / radius (variance is the learnable one)."""
    return torch.exp(10.0 * variance).clamp(1e-6, 1e6) / float(radius)


@torch.no_grad()
def sphere_trace(
    field: SDFLike, rays: Rays, config: NeuSConfig, radius: float
) -> tuple[Tensor, Tensor, Tensor]:
    """First surface crossing per ray, without gradients.

    Returns (t_hit (N,) with inf where no hit, t_centre (N,) the hit or the closest approach,
    f_min (N,) the smallest traced sdf (inf for empty intervals)). Lengths in metres.
    """
    n = len(rays)
    near, far = rays.near, rays.far
    t = near.clone()
    best_f = torch.full((n,), math.inf)
    best_t = near.clone()
    hit = torch.zeros(n, dtype=torch.bool)
    active = far > near
    tol, max_step = config.hit_tol * radius, config.trace_max_step * radius
    for _ in range(config.trace_iters):
        ia = active.nonzero().squeeze(1)
        if ia.numel() == 0:
            break
        ta, na = t[ia], near[ia]
        f = field.sdf(rays.origins[ia] + ta[:, None] * rays.directions[ia]).reshape(-1)
        f = f.to(torch.float32)
        better = f < best_f[ia]
        best_f[ia] = torch.where(better, f, best_f[ia])
        best_t[ia] = torch.where(better, ta, best_t[ia])
        # a hit: on the surface, or inside where no step back is possible (started inside)
        h = (f.abs() <= tol) | ((f < 0) & (ta <= na))
        tn = (ta + (config.trace_step * f).clamp(-max_step, max_step)).clamp(min=na)
        out = (tn >= far[ia]) & ~h
        hit[ia] = h
        t[ia] = torch.where(h, ta, tn.clamp(max=far[ia]))
        active[ia] = ~(h | out)
    # still inside after the last iteration: the surface lies just behind, count it as a hit
    ia = active.nonzero().squeeze(1)
    if ia.numel():
        f = field.sdf(rays.origins[ia] + t[ia, None] * rays.directions[ia]).reshape(-1)
        hit[ia] = f.to(torch.float32) < 0
        best_f[ia] = torch.minimum(best_f[ia], f.to(torch.float32))
    centre = torch.where(hit, t, best_t)
    return torch.where(hit, t, torch.full_like(t, math.inf)), centre, best_f


def _band_edges(
    lo: Tensor, hi: Tensor, samples: int, generator: torch.Generator | None
) -> Tensor:
    """(M, samples+1) sorted distances from lo to hi: even, or jittered within strata."""
    k = torch.arange(samples + 1, dtype=torch.float32)
    frac = k.expand(lo.shape[0], -1).clone()
    if generator is not None and samples > 1:
        jit = torch.rand(lo.shape[0], samples - 1, generator=generator) - 0.5
        frac[:, 1:-1] += jit
    frac = frac / samples
    return lo[:, None] + (hi - lo)[:, None] * frac


def _g(u: Tensor) -> Tensor:
    """Antiderivative of u * sigmoid'(u): u sigmoid(u) - softplus(u), evaluated stably."""
    pos = -(F.softplus(-u) + u * torch.sigmoid(-u))
    neg = u * torch.sigmoid(u) - F.softplus(u)
    return torch.where(u >= 0, pos, neg)


def _section_fraction(ua: Tensor, ub: Tensor) -> Tensor:
    """Where in each section (0 = start, 1 = end) the NeuS weight's mean lies.

    With u = s * sdf linear across the section, the weight density is proportional to
    sigmoid'(u); its mean is ``(G(ua) - G(ub)) / (Phi(ua) - Phi(ub))`` with ``G = _g``. This is
    the zero crossing for a sharp surface and keeps a planar surface's expected depth exact
    at any s. Sections with (numerically) no weight, or where the sdf grows, use the midpoint.
    """
    du = ua - ub
    # the density is negligible beyond |u| = _U_MAX: clamp there (no denormal gradients)
    uac, ubc = ua.clamp(-_U_MAX, _U_MAX), ub.clamp(-_U_MAX, _U_MAX)
    mass = torch.sigmoid(uac) - torch.sigmoid(ubc)
    ok = (du > 1e-6) & (mass > 1e-6)
    one = torch.ones_like(du)
    mean_u = (_g(uac) - _g(ubc)) / torch.where(ok, mass, one)
    frac = torch.where(ok, (ua - mean_u) / torch.where(ok, du, one), 0.5 * one)
    return frac.clamp(0.0, 1.0)


def _refine_hits(t_hit: Tensor, idx: Tensor, t_edges: Tensor, f: Tensor) -> Tensor:
    """t_hit with each sampled ray's first sign change in the band (linear zero) where any."""
    cross = (f[:, :-1] > 0) & (f[:, 1:] <= 0)
    has = cross.any(1)
    if not bool(has.any()):
        return t_hit
    first = cross.to(torch.uint8).argmax(1, keepdim=True)
    fa, fb = f.gather(1, first)[:, 0], f.gather(1, first + 1)[:, 0]
    ta, tb = t_edges.gather(1, first)[:, 0], t_edges.gather(1, first + 1)[:, 0]
    t0 = ta + fa / torch.where(has, fa - fb, torch.ones_like(fa)) * (tb - ta)
    out = t_hit.clone()
    out[idx[has]] = t0[has].detach()
    return out


def _sharpness(inv_s: Tensor | float, radius: float) -> Tensor:
    """``inv_s`` as a 0-d tensor, checked (with the radius) to be positive."""
    s = torch.as_tensor(inv_s, dtype=torch.float32)
    if s.numel() != 1 or not bool(s.detach() > 0):
        raise TactbenchError(f"inv_s must be one positive number (1/metres), got {inv_s}")
    if not radius > 0:
        raise TactbenchError(f"render radius must be a positive number of metres, got {radius}")
    return s.reshape(())


def _section_weights(u: Tensor) -> Tensor:
    """NeuS weights (M, S) of the sections between samples of ``u = s * sdf`` (M, S+1):
    discrete opacity from the logistic CDF, times the exclusive transmittance."""
    log_phi = F.logsigmoid(u.clamp(-_U_MAX, _U_MAX))
    log_keep = (log_phi[:, 1:] - log_phi[:, :-1]).clamp(max=0.0)  # log(1 - alpha)
    alpha = -torch.expm1(log_keep)
    log_t = torch.cumsum(log_keep, dim=1) - log_keep  # exclusive: log transmittance
    return alpha * torch.exp(log_t.clamp(min=-2 * _U_MAX))


def _ray_normals(field: SDFLike, nrm: Tensor | None, w: Tensor, w_sum: Tensor, frac: Tensor,
                 t_rep: Tensor, centre: Tensor, origins: Tensor, dirs: Tensor) -> Tensor:
    """(M,3) world normal of each sampled ray, not unit: sum_i w_i n_i of the sections'
    interpolated normals where ``nrm`` (M,S+1,3) is given ("composite"), else opacity
    ``w_sum`` (M,) x the normal at the expected point (``centre`` (M,) where the ray has no
    weight; "surface"). ``w_sum`` is the caller's tensor, not recomputed: a second sum would
    change the order in which the backward pass adds up ``w``'s gradients, hence the fit."""
    if nrm is not None:
        n_rep = nrm[:, :-1] + frac[..., None] * (nrm[:, 1:] - nrm[:, :-1])
        return (w[..., None] * n_rep).sum(1)
    t_mean = torch.where(w_sum > 1e-6, (w * t_rep).sum(1) / w_sum.clamp(min=1e-6), centre)
    _, n_s = field.sdf_and_normal(origins + t_mean[:, None] * dirs)
    return w_sum[:, None] * n_s.reshape(len(w), 3)


def render_rays(
    field: SDFLike,
    rays: Rays,
    inv_s: Tensor | float,
    config: NeuSConfig,
    radius: float,
    generator: torch.Generator | None = None,
    background: Tensor | None = None,
    tracer: SDFLike | None = None,
) -> dict[str, Tensor]:
    """Volume-render N rays (module docstring for the algorithm).

    inv_s: scalar NeuS sharpness s > 0 in 1/metres (differentiable); radius: scene-bound
    radius in metres (scales the config's lengths); generator: jitters the band samples
    (training), None = deterministic; background: (3,) added to ``normal`` as
    ``(1 - opacity) * background``; tracer: the SDF that step 1 traces (default ``field``;
    e.g. a :class:`~reconstruct.geometry.GridSDF` copy of it: only its ``sdf`` is read).
    Returns (N = len(rays), M = rays that got samples, S = config.band_samples):
      depth (N,) sum_i w_i t_i (metres along the unit direction; 0 where empty; divide by
        opacity for the expected distance of a partly opaque ray), z_depth (N,) = depth *
        z_scale when the rays carry it, normal (N,3) world sum_i w_i n_i (not unit;
        "surface" mode: opacity * n(expected point)),
      opacity (N,) sum_i w_i, t_surface (N,) first surface crossing (no grad): the band's
        first sign change (linear zero) where it has one, else the sphere-traced hit, else inf,
      ray_index (M,) which rays were sampled, points (M,S+1,3) their sample points (no grad;
      e.g. for an eikonal term), sdf_samples (M,S+1) sdf there (with grad), weights (M,S).
    """
    s = _sharpness(inv_s, radius)
    n, samples = len(rays), config.band_samples
    t_hit, centre, f_min = sphere_trace(tracer or field, rays, config, radius)
    h = float((config.band_sharpness / s.detach()).clamp(config.band_min * radius,
                                                          config.band_max * radius))
    idx = ((rays.far > rays.near) & (f_min < h)).nonzero().squeeze(1)
    sub_near, sub_far, c = rays.near[idx], rays.far[idx], centre[idx]
    lo = torch.maximum(c - h, sub_near)
    hi = torch.minimum(c + config.band_behind * h, sub_far)
    t_edges = _band_edges(lo, hi, samples, generator)  # (M,S+1)
    origins, dirs = rays.origins[idx], rays.directions[idx]
    pts = (origins[:, None, :] + t_edges[..., None] * dirs[:, None, :]).detach()
    m = idx.numel()
    composite = config.normals == "composite"
    nrm = None  # (M,S+1,3) sample normals, "composite" mode only
    if m == 0:
        f, nrm = torch.zeros(0, samples + 1), torch.zeros(0, samples + 1, 3)
    elif composite:
        f, nrm = field.sdf_and_normal(pts.reshape(-1, 3))
        f, nrm = f.reshape(m, samples + 1), nrm.reshape(m, samples + 1, 3)
    else:
        f = field.sdf(pts.reshape(-1, 3)).reshape(m, samples + 1)
    u = s * f
    w = _section_weights(u)
    frac = _section_fraction(u[:, :-1], u[:, 1:])
    t_rep = t_edges[:, :-1] + frac * (t_edges[:, 1:] - t_edges[:, :-1])
    w_sum = w.sum(1)
    n_sub = _ray_normals(field, nrm, w, w_sum, frac, t_rep, c, origins, dirs)
    t_hit = _refine_hits(t_hit, idx, t_edges, f.detach())
    depth = torch.zeros(n).index_copy(0, idx, (w * t_rep).sum(1))
    opacity = torch.zeros(n).index_copy(0, idx, w_sum)
    normal = torch.zeros(n, 3).index_copy(0, idx, n_sub)
    if background is not None:
        bg = torch.as_tensor(background, dtype=torch.float32).reshape(1, 3)
        normal = normal + (1.0 - opacity)[:, None] * bg
    out = {
        "depth": depth,
        "normal": normal,
        "opacity": opacity,
        "t_surface": t_hit,
        "ray_index": idx,
        "points": pts,
        "sdf_samples": f,
        "weights": w,
    }
    if rays.z_scale is not None:
        out["z_depth"] = depth * rays.z_scale
    return out
