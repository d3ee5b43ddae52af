"""Stage-1 settings: one nested frozen config, and its named profiles (docs/methods.md).

``Stage1Config`` holds the field (:class:`~reconstruct.geometry.SDFFieldConfig`), the renderer
(:class:`~reconstruct.render.NeuSConfig`), the tactile sampler, the loss weights, the optimiser,
the initialisation and the meshing. Guidance is not part of it: ``touchanything`` owns a
:class:`~reconstruct.guidance.GuidanceConfig` and hands it to the fit. Lengths in metres;
weights act on losses measured in bound radii. A profile is one whole value of the config.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from reconstruct.geometry import SDFFieldConfig, get_grid_profile, get_sdf_profile
from reconstruct.losses import RESIDUAL_KINDS
from reconstruct.render import NeuSConfig, get_profile
from tactbench.errors import TactbenchError, named

INITS = ("sphere", "hull")
FALLBACKS = ("hull", "fail")


def _require(ok: bool, what: str, need: str) -> None:
    if not ok:
        raise TactbenchError(f"bad stage-1 {what} settings: need {need}")


@dataclass(frozen=True)
class SamplerConfig:
    """Samples of one step (:mod:`reconstruct.stage1.sampler`).

    rays: contact rays (SDF terms); normal_rays: how many of them get a normal (finite
    differences); render_rays: contact rays volume-rendered for the depth and normal L1
    (0: none); free_points: free-space points in the sensors' volumes; path_points: free-space
    points in the tubes the sensors' approaches swept (touches that carry ``approach_start``,
    i.e. active touch; nothing is drawn for others; 0 by default: at cpu-fast they open
    cavities only in part and did not lower the EMD on train seeds, docs/active.md);
    eikonal_points: uniform
    points in the bound cube; hull_points: points of the hull term (``LossWeights.hull > 0``).
    band_in, band_out: depth of the SDF bands behind / in front of the observed surface;
    free_depth: the free segment starts this far behind the gel; free_clearance: it stops this
    far before the undeformed gel plane on pixels without contact.
    """

    rays: int = 2048
    normal_rays: int = 512
    render_rays: int = 0
    free_points: int = 2048
    path_points: int = 0
    eikonal_points: int = 1024
    hull_points: int = 2048
    band_in: float = 1e-3
    band_out: float = 3e-3
    free_depth: float = 1e-2
    free_clearance: float = 1.5e-3

    def __post_init__(self) -> None:
        _require(self.rays >= 1 and 0 <= self.normal_rays <= self.rays, "sampler",
                 "rays >= 1 and 0 <= normal_rays <= rays")
        _require(min(self.render_rays, self.free_points, self.path_points, self.eikonal_points,
                     self.hull_points) >= 0, "sampler", "point counts >= 0")
        _require(min(self.band_in, self.band_out, self.free_clearance) >= 0
                 and self.free_depth > 0, "sampler", "bands and clearances >= 0, free_depth > 0")


@dataclass(frozen=True)
class LossWeights:
    """Weights of the stage-1 terms (:mod:`reconstruct.stage1.tactile_loss`).

    kind: "l1" or "l2" penalty of the SDF, band and free-space terms; sdf, band, free, eikonal,
    depth: weights; normal: (start, end) of the normal weight, ramped linearly over
    normal_ramp_steps from step 0; hull: weight of the convex-hull term where no touch is
    (:mod:`reconstruct.stage1.hull_init`; 0: off).
    """

    kind: str = "l1"
    sdf: float = 10.0
    band: float = 10.0
    free: float = 10.0
    eikonal: float = 1.0
    depth: float = 0.0
    normal: tuple[float, float] = (0.1, 4.0)
    normal_ramp_steps: int = 600
    hull: float = 0.0

    def __post_init__(self) -> None:
        _require(self.kind in RESIDUAL_KINDS, "loss", f"kind in {RESIDUAL_KINDS}")
        _require(min(self.sdf, self.band, self.free, self.eikonal, self.depth, self.hull) >= 0
                 and self.normal_ramp_steps >= 0, "loss", "weights >= 0")


@dataclass(frozen=True)
class OptimiserConfig:
    """AdamW (eps 1e-15) over the field and the NeuS variance.

    steps: optimisation steps; lr_grid, lr_net, lr_variance: learning rates of the hash grid,
    the MLP and the variance; lr_decay: final learning-rate factor of an exponential decay over
    the steps (1: constant).
    """

    steps: int = 500
    lr_grid: float = 1e-2
    lr_net: float = 1e-3
    lr_variance: float = 1e-3
    betas: tuple[float, float] = (0.9, 0.99)
    weight_decay: float = 0.0
    lr_decay: float = 0.1

    def __post_init__(self) -> None:
        _require(self.steps >= 1 and 0 < self.lr_decay <= 1, "optimiser",
                 "steps >= 1 and lr_decay in (0, 1]")


@dataclass(frozen=True)
class InitConfig:
    """The start of the fit: the field's sphere, or the convex hull of the contact points.

    kind: "sphere" (the field's sphere bias) or "hull" (first fit the hull's SDF for ``steps``
    steps of ``points`` points: a shape built from the touches only); noise: std (metres) of
    the hull-surface samples; near, far: hull points within near of a contact point weigh 0,
    rising to 1 at far (the hull term ``LossWeights.hull`` only).
    """

    kind: str = "hull"
    steps: int = 200
    points: int = 4096
    noise: float = 5e-3
    near: float = 5e-3
    far: float = 1.5e-2

    def __post_init__(self) -> None:
        _require(self.kind in INITS, "init", f"kind in {INITS}")
        _require(self.steps >= 0 and self.points >= 1 and 0 <= self.near <= self.far,
                 "init", "steps >= 0, points >= 1, 0 <= near <= far")


@dataclass(frozen=True)
class MeshingConfig:
    """resolution: marching-cubes grid per axis; fallback: "hull" (the contact points' convex
    hull, with a note, when the field has no surface in the bound) or "fail" (raise)."""

    resolution: int = 128
    fallback: str = "hull"

    def __post_init__(self) -> None:
        _require(self.resolution >= 16 and self.fallback in FALLBACKS, "meshing",
                 f"resolution >= 16 and fallback in {FALLBACKS}")


@dataclass(frozen=True)
class Stage1Config:
    """Stage-1 settings (module docstring).

    bound_margin: ``bound_from_points`` margin around the contact points; log_every: history
    and progress interval; threads: torch threads inside the method (``TACTBENCH_TORCH_THREADS``
    overrides; fixed so that ``--jobs N`` reproduces ``--jobs 1``).
    """

    field: SDFFieldConfig = dataclasses.field(default_factory=lambda: get_sdf_profile("cpu-fast"))
    renderer: NeuSConfig = dataclasses.field(default_factory=lambda: get_profile("cpu-fast"))
    sampler: SamplerConfig = dataclasses.field(default_factory=SamplerConfig)
    losses: LossWeights = dataclasses.field(default_factory=LossWeights)
    optimiser: OptimiserConfig = dataclasses.field(default_factory=OptimiserConfig)
    init: InitConfig = dataclasses.field(default_factory=InitConfig)
    meshing: MeshingConfig = dataclasses.field(default_factory=MeshingConfig)
    bound_margin: float = 1.5
    log_every: int = 50
    threads: int = 1

    def __post_init__(self) -> None:
        _require(self.bound_margin >= 1 and self.log_every >= 1 and self.threads >= 1,
                 "top-level", "bound_margin >= 1, log_every >= 1, threads >= 1")

    @classmethod
    def profiles(cls) -> dict[str, Stage1Config]:
        """``cpu-fast`` (the defaults): CI and the demo; ``paper``: the published stage-1
        settings (sphere init, volume-rendered depth on 16384 rays, 7000 steps)."""
        paper_field = dataclasses.replace(
            get_sdf_profile("paper"),
            grid=dataclasses.replace(get_grid_profile("paper"), log2_table=20))
        paper = cls(
            field=paper_field,
            renderer=get_profile("paper"),
            sampler=SamplerConfig(rays=16384, normal_rays=4096, render_rays=16384,
                                  free_points=16384, eikonal_points=4096),
            losses=LossWeights(kind="l2", sdf=12000.0, band=12000.0, free=12000.0,
                               eikonal=0.5, depth=20.0, normal=(0.1, 4.0),
                               normal_ramp_steps=6000),
            optimiser=OptimiserConfig(steps=7000, lr_decay=1.0),
            init=InitConfig(kind="sphere", steps=0),
            meshing=MeshingConfig(resolution=256),
            log_every=100,
        )
        return {"cpu-fast": cls(), "paper": paper}

    @classmethod
    def profile(cls, name: str) -> Stage1Config:
        """The profile called ``name`` (TactbenchError names the known ones)."""
        return named(cls.profiles(), name, "stage-1 profile")
