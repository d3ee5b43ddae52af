"""SDFField: hash-grid + shallow-MLP signed distance field with a sphere bias (world metres).

Inside the field, points live in the bound's unit cube ``u = (x - centre) / radius`` in
[-1, 1]^3; the hash grid sees ``(u + 1) / 2`` in [0, 1]^3. The unit-cube SDF is
``f(u) = mlp(encoding(u)) + (|u| - sphere_radius)`` and the world SDF is ``radius * f(u)``
(metres, negative inside), so at initialisation (tiny grid, bias-free MLP) the field is the
sphere of radius ``sphere_radius * bound.radius`` about the bound centre. Gradients w.r.t. world
points equal gradients of ``f`` w.r.t. ``u`` (the scale cancels), so |grad| = 1 is the eikonal
target in both frames. Outward normals are +grad(sdf), normalised.

Normals (``normals``): "finite-difference" (6-point central differences, second-order; or
the 4-point tetrahedral stencil, first-order, with ``fd_points=4``) with a step ``eps`` that
follows the grid: "progressive" (Neuralangelo / threestudio: eps = cell size of the finest
active hash level, so it shrinks as levels unlock) or "anneal" (geometric from fd_eps_start
to fd_eps_end over fd_anneal_steps); or "autograd" (analytic gradient with
``create_graph=True`` so eikonal/normal losses backpropagate).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from reconstruct.geometry.bound import SceneBound
from reconstruct.geometry.hash_grid import PROFILES, HashEncoding, HashGridConfig
from tactbench.errors import TactbenchError, named

FIELD_NORMALS = ("finite-difference", "autograd")
FD_SCHEDULES = ("progressive", "anneal")
_TETRA = ((1.0, -1.0, -1.0), (-1.0, -1.0, 1.0), (-1.0, 1.0, -1.0), (1.0, 1.0, 1.0))


@dataclass(frozen=True)
class SDFFieldConfig:
    """SDF field settings (unit-cube lengths are fractions of the bound radius).

    grid: hash-grid settings; hidden/layers: MLP width and number of hidden layers (ReLU,
    no biases, like tiny-cuda-nn's FullyFusedMLP); sphere_radius: radius of the initial
    sphere in unit-cube coordinates. The paper's 0.3 is relative to threestudio's scene
    radius 1.0 with objects normalised independently of it; here the bound is fitted to the
    touches (contact points reach 1/margin = 0.67 of the radius at the default margin 1.5), so
    0.5 starts the sphere inside the touched surface at about 3/4 of its extent.
    normals: "finite-difference" or "autograd"; fd_points: 6 (central) or 4 (tetrahedral);
    fd_schedule: "progressive" or "anneal"; fd_eps_start / fd_eps_end: anneal end points, and
    fd_eps_end is also the floor of the progressive step (unit-cube units);
    fd_anneal_steps: steps of the anneal.
    """

    grid: HashGridConfig = field(default_factory=HashGridConfig)
    hidden: int = 64
    layers: int = 1
    sphere_radius: float = 0.5
    normals: str = "finite-difference"
    fd_points: int = 6
    fd_schedule: str = "progressive"
    fd_eps_start: float = 2.0 / 16
    fd_eps_end: float = 1e-4
    fd_anneal_steps: int = 4000

    def __post_init__(self) -> None:
        checks = [
            (self.hidden >= 1 and self.layers >= 1, "hidden and layers must be >= 1"),
            (0.0 < self.sphere_radius < 1.0, "sphere_radius must be in (0, 1) (unit cube)"),
            (self.normals in FIELD_NORMALS, f"normals must be one of {FIELD_NORMALS}"),
            (self.fd_points in (4, 6), "fd_points must be 4 or 6"),
            (self.fd_schedule in FD_SCHEDULES, f"fd_schedule must be one of {FD_SCHEDULES}"),
            (self.fd_eps_start > 0 and self.fd_eps_end > 0, "fd eps must be > 0"),
            (self.fd_anneal_steps >= 1, "fd_anneal_steps must be >= 1"),
        ]
        for ok, msg in checks:
            if not ok:
                raise TactbenchError(f"bad SDF field config: {msg}; fix SDFFieldConfig")


SDF_PROFILES: dict[str, SDFFieldConfig] = {
    "paper": SDFFieldConfig(grid=PROFILES["paper"]),
    "cpu-fast": SDFFieldConfig(grid=PROFILES["cpu-fast"]),
}


def get_sdf_profile(name: str) -> SDFFieldConfig:
    """The named SDFFieldConfig (``SDF_PROFILES``)."""
    return named(SDF_PROFILES, name, "SDF field profile")


class SDFField(nn.Module):
    """Neural SDF over a SceneBound; implements the renderer's SDFLike protocol.

    sdf(x): (N, 3) world metres -> (N,) metres; sdf_and_normal(x) -> ((N,), (N, 3) unit
    outward, differentiable); gradient(x) -> (N, 3) unnormalised (eikonal). ``seed`` fixes
    the initial parameters (same seed, same field).
    """

    def __init__(
        self,
        config: SDFFieldConfig | None = None,
        bound: SceneBound | None = None,
        seed: int = 0,
    ) -> None:
        super().__init__()
        if bound is None:
            raise TactbenchError("SDFField needs a SceneBound; build one with bound_from_points")
        self.config = config or SDFFieldConfig()
        self.bound = bound
        self.radius = float(bound.radius)
        self.register_buffer("centre", torch.tensor(bound.centre.tolist(), dtype=torch.float32))
        self.encoding = HashEncoding(self.config.grid, seed=seed)
        dims = [self.encoding.out_dim] + [self.config.hidden] * self.config.layers
        mods: list[nn.Module] = []
        for a, b in zip(dims[:-1], dims[1:], strict=True):
            mods += [nn.Linear(a, b, bias=False), nn.ReLU()]
        mods.append(nn.Linear(dims[-1], 1, bias=False))
        self.mlp = nn.Sequential(*mods)
        gen = torch.Generator().manual_seed(int(seed) + 1)
        for m in self.mlp:
            if isinstance(m, nn.Linear):  # nn.Linear's default init, from the seeded generator
                nn.init.kaiming_uniform_(m.weight, a=math.sqrt(5), generator=gen)
        self._step = 0
        self.encoding.set_step(0)
        self.register_buffer("_tetra", torch.tensor(_TETRA), persistent=False)

    # -- schedule --------------------------------------------------------------------------
    def set_step(self, step: int) -> None:
        """Advance the progressive schedules (hash levels and finite-difference step)."""
        self._step = int(step)
        self.encoding.set_step(step)

    @property
    def fd_eps(self) -> float:
        """Current finite-difference step in unit-cube units (fraction of the bound radius)."""
        cfg = self.config
        if cfg.fd_schedule == "progressive":
            # cell of the finest active level: [0,1] cube fraction * 2 = [-1,1] units
            return max(2.0 * self.encoding.finest_active_cell(), cfg.fd_eps_end)
        t = min(self._step / cfg.fd_anneal_steps, 1.0)
        return math.exp((1 - t) * math.log(cfg.fd_eps_start) + t * math.log(cfg.fd_eps_end))

    @property
    def fd_eps_world(self) -> float:
        """Current finite-difference step in metres."""
        return self.fd_eps * self.radius

    # -- evaluation ------------------------------------------------------------------------
    def _check(self, x: Tensor) -> Tensor:
        if not isinstance(x, Tensor) or x.ndim != 2 or x.shape[1] != 3:
            shape = tuple(x.shape) if isinstance(x, Tensor) else type(x).__name__
            raise TactbenchError(f"SDFField expects a tensor of points (N, 3), got {shape}")
        return x

    def unit_sdf(self, u: Tensor) -> Tensor:
        """f(u): (N, 3) unit-cube coordinates -> (N,) SDF in unit-cube units."""
        u = u.to(self.centre.dtype)
        enc = self.encoding((u + 1.0) * 0.5)
        return self.mlp(enc)[:, 0] + (u.norm(dim=-1) - self.config.sphere_radius)

    def to_unit(self, x: Tensor) -> Tensor:
        """World metres (N, 3) -> unit-cube coordinates (N, 3)."""
        return (x.to(self.centre.dtype) - self.centre) / self.radius

    def sdf(self, x: Tensor) -> Tensor:
        """(N, 3) world metres -> (N,) signed distance in metres (negative inside)."""
        return self.unit_sdf(self.to_unit(self._check(x))) * self.radius

    def forward(self, x: Tensor) -> Tensor:
        return self.sdf(x)

    def sdf_and_gradient(self, x: Tensor, eps: float | None = None) -> tuple[Tensor, Tensor]:
        """(N, 3) world metres -> (sdf (N,) metres, grad (N, 3) unnormalised, |grad| ~ 1).

        Uses the configured normal mode, or finite differences with step ``eps`` (unit-cube
        units) when given; both outputs are differentiable w.r.t. the parameters (autograd
        mode uses create_graph when grad mode is on).
        """
        u = self.to_unit(self._check(x))
        if eps is None and self.config.normals == "autograd":
            return self._autograd(u)
        f, grad = self._finite_differences(u, self.fd_eps if eps is None else float(eps), True)
        return f * self.radius, grad

    def _finite_differences(self, u: Tensor, eps: float, centre: bool
                            ) -> tuple[Tensor | None, Tensor]:
        """(unit SDF at ``u`` (N,) when ``centre`` else None, (N, 3) finite-difference
        gradient with step ``eps``), one field evaluation for all stencil points."""
        n, c = u.shape[0], int(centre)
        if self.config.fd_points == 6:
            eye = torch.eye(3, dtype=u.dtype, device=u.device) * eps
            pts = [u] * c + [(u[:, None, :] + eye).reshape(-1, 3),
                             (u[:, None, :] - eye).reshape(-1, 3)]
            f = self.unit_sdf(torch.cat(pts))
            plus = f[c * n:(c + 3) * n].reshape(n, 3)
            minus = f[(c + 3) * n:].reshape(n, 3)
            grad = (plus - minus) / (2 * eps)
        else:
            k = self._tetra.to(u.dtype)
            f = self.unit_sdf(torch.cat([u] * c + [(u[:, None, :] + eps * k).reshape(-1, 3)]))
            grad = (f[c * n:].reshape(n, 4, 1) * k).sum(1) / (4 * eps)
        return (f[:n] if centre else None), grad

    def _autograd(self, u: Tensor) -> tuple[Tensor, Tensor]:
        outer = torch.is_grad_enabled()
        with torch.enable_grad():
            uu = u if u.requires_grad else u.detach().requires_grad_(True)
            f = self.unit_sdf(uu)
            (grad,) = torch.autograd.grad(
                f, uu, torch.ones_like(f), create_graph=outer, retain_graph=outer
            )
        if not outer:
            f, grad = f.detach(), grad.detach()
        return f * self.radius, grad

    def sdf_and_normal(self, x: Tensor, eps: float | None = None) -> tuple[Tensor, Tensor]:
        """(N, 3) world metres -> (sdf (N,) metres, unit outward normal (N, 3)); ``eps`` as in
        :meth:`sdf_and_gradient`."""
        s, g = self.sdf_and_gradient(x, eps)
        return s, F.normalize(g, dim=-1, eps=1e-12)

    def gradient(self, x: Tensor) -> Tensor:
        """(N, 3) world metres -> (N, 3) unnormalised SDF gradient (for the eikonal loss); with
        finite differences the stencil alone is evaluated (no value at ``x``)."""
        if self.config.normals == "autograd":
            return self.sdf_and_gradient(x)[1]
        return self._finite_differences(self.to_unit(self._check(x)), self.fd_eps, False)[1]

    # -- optimisation ----------------------------------------------------------------------
    def param_groups(self, lr_grid: float = 1e-2, lr_net: float = 1e-3) -> list[dict]:
        """AdamW parameter groups: hash table at ``lr_grid``, MLP at ``lr_net`` (paper values).

        Each group carries a "name" ("grid" / "net"); weight decay is left to the caller.
        """
        return [
            {"params": [self.encoding.table], "lr": lr_grid, "name": "grid"},
            {"params": list(self.mlp.parameters()), "lr": lr_net, "name": "net"},
        ]


@dataclass(frozen=True, eq=False)
class SmoothedNormals:
    """A view of the field ``base`` for the renderer whose normals are finite differences
    over ``eps`` (unit-cube units, i.e. bound radii): normal maps whose pixels average about
    ``2 eps`` of surface, as supersampled renders of a mesh do. No parameters of its own."""

    base: SDFField
    eps: float

    def sdf(self, x: Tensor) -> Tensor:
        return self.base.sdf(x)

    def sdf_and_normal(self, x: Tensor) -> tuple[Tensor, Tensor]:
        return self.base.sdf_and_normal(x, self.eps)
