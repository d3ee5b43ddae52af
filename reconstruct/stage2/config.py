"""Stage-2 settings: one frozen config and its named profiles (docs/methods.md).

Stage 2 (DMTet) turns the stage-1 SDF into per-vertex SDF values and offsets on a tetrahedral
grid over the scene bound and refines the surface that marching tetrahedra extract from them.
Lengths are in bound radii (the stage-1 field's unit) unless a name says metres; ``steps = 0``
skips stage 2.
"""

from __future__ import annotations

from dataclasses import dataclass

from tactbench.errors import TactbenchError, named


@dataclass(frozen=True)
class Stage2Weights:
    """Weights of the stage-2 terms (:mod:`reconstruct.stage2.tactile_loss`).

    depth: L1 of the rasterised against the observed range on contact pixels; normal: L1 of the
    interpolated against the observed unit normal there; surface: distance of the observed
    contact points to the mesh (what a pixel that misses the mesh still pulls on); free: how far
    the mesh reaches into a sensor's empty volume on pixels without contact; consistency: the
    normal-consistency smoothness of neighbouring faces; sds: the guidance loss; anchor: the
    mean of ``w |sdf - sdf_stage1|`` over the grid vertices, ``w`` rising from 0 within
    ``Stage2Config.anchor_range[0]`` of a contact point to 1 beyond ``[1]`` (keeps untouched,
    thin parts from eroding under the smoothness term; 0: off).
    """

    depth: float = 25.0
    normal: float = 5.0
    surface: float = 25.0
    free: float = 25.0
    consistency: float = 300.0
    sds: float = 1.0
    anchor: float = 0.0

    def __post_init__(self) -> None:
        if min(self.depth, self.normal, self.surface, self.free, self.consistency,
               self.sds, self.anchor) < 0:
            raise TactbenchError("bad stage-2 loss settings: need weights >= 0")


@dataclass(frozen=True)
class Stage2Config:
    """Stage-2 settings (module docstring).

    steps: refinement steps (0: no stage 2); resolution: cubes per axis of the tet grid over
    the bound cube (the paper's 256); band: half-width in cells of the band of cubes kept
    around the stage-1 surface; level: the stage-1 SDF value taken as the surface (bound radii;
    the paper: -0.03 for simulated objects, 0 for real ones); deform: largest vertex offset in
    cells; lr_sdf, lr_deform: Adam learning rates; touches: at most this many touches a step
    (the paper's 32); contact_rays, free_rays: sampled sensor pixels with and without contact
    a step; free_clearance: metres before the undeformed gel plane that a pixel without
    contact keeps empty; ray_start: metres behind the gel where the touch rays start (nearer
    lies inside the sensor's body); anchor_range: (near, far) metres of the anchor term's
    weight (:class:`Stage2Weights`); views, view_size: guided orbit views a step and their side
    in pixels (the guidance area-averages them to its own resolution: 64 is the embedded
    prior's 32 supersampled 2x2, like its training renders; 0 views: no guidance); grad_ratio:
    cap on the SDS gradient norm against the tactile one (0: none); weights:
    :class:`Stage2Weights`; log_every: history interval; keep_parts: the result keeps the
    connected parts with at least this fraction of the largest part's faces (1: the largest
    alone; 0: all; 0.01 keeps a thin part that came loose, like a guitar's neck, and drops
    specks).
    """

    steps: int = 30
    resolution: int = 96
    band: float = 3.0
    level: float = 0.0
    deform: float = 0.45
    lr_sdf: float = 2e-3
    lr_deform: float = 2e-2
    touches: int = 32
    contact_rays: int = 4096
    free_rays: int = 2048
    free_clearance: float = 1.5e-3
    ray_start: float = 1e-2
    anchor_range: tuple[float, float] = (5e-3, 1.5e-2)
    views: int = 0
    view_size: int = 64
    grad_ratio: float = 0.3
    weights: Stage2Weights = Stage2Weights()
    log_every: int = 10
    keep_parts: float = 0.01

    def __post_init__(self) -> None:
        ok = (self.steps >= 0 and self.resolution >= 8 and self.band >= 0.5
              and 0 <= self.deform < 0.5 and min(self.lr_sdf, self.lr_deform) >= 0
              and self.touches >= 1 and self.contact_rays >= 1 and self.free_rays >= 0
              and min(self.free_clearance, self.ray_start) >= 0 and self.views >= 0
              and 0 <= self.anchor_range[0] <= self.anchor_range[1]
              and self.view_size >= 8 and self.grad_ratio >= 0 and self.log_every >= 1
              and 0 <= self.keep_parts <= 1)
        if not ok:
            raise TactbenchError(
                "bad stage-2 settings: need steps >= 0, resolution >= 8, band >= 0.5, "
                "0 <= deform < 0.5, learning rates >= 0, touches >= 1, contact_rays >= 1, "
                "free_rays >= 0, views >= 0, view_size >= 8, grad_ratio >= 0, "
                "0 <= anchor_range near <= far, 0 <= keep_parts <= 1")

    @classmethod
    def profiles(cls) -> dict[str, Stage2Config]:
        """``cpu-fast`` (the defaults, chosen on training seeds: docs/methods.md): grid 96,
        30 steps (60 scored the same within 0.3 % there, in twice the time: docs/prior.md),
        normal consistency 300, no guidance (it did not lower the EMD there and cost 60 %
        more); ``paper``: grid 256, the paper's weights, learning rate and threshold
        -0.03, 4 views at 512 (area-averaged down to the embedded prior's 32 pixels)."""
        paper = cls(steps=2000, resolution=256, level=-0.03, lr_sdf=1e-2, lr_deform=1e-2,
                    contact_rays=16384, free_rays=8192, views=4, view_size=512, grad_ratio=0.0,
                    weights=Stage2Weights(surface=0.0, free=0.0, consistency=100.0),
                    log_every=100)
        return {"cpu-fast": cls(), "paper": paper}

    @classmethod
    def profile(cls, name: str) -> Stage2Config:
        """The profile called ``name`` (TactbenchError names the known ones)."""
        return named(cls.profiles(), name, "stage-2 profile")
