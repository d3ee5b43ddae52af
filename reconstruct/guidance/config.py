"""Guidance settings: the SDS schedule every backend reads, and the whole guidance config.

:class:`SDSConfig` is what a backend receives (CFG, weighting, timestep schedule).
:class:`GuidanceConfig` is everything about guidance in a reconstruction, owned by the
``touchanything`` method: which backend, its files, when and how strongly SDS acts on stage 1,
the views it sees (:class:`ViewConfig`) and the SDS schedule. Lengths in metres.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from tactbench.errors import TactbenchError, named

CFG_FORMS = ("threestudio", "standard", "csd")
WEIGHTINGS = ("sds", "fantasia3d", "uniform")
BACKENDS = ("prior", "sd", "none")


def negative_prompt(template: str, prompt: str) -> str:
    """CFG's unconditional prompt: ``template`` with ``{prompt}`` replaced by ``prompt``."""
    return template.replace("{prompt}", prompt)


@dataclass(frozen=True)
class SDSConfig:
    """Settings shared by every SDS backend (defaults: TouchAnything's public stage-1 config).

    Attributes:
        guidance_scale: classifier-free guidance scale ``s`` (paper: 35, in the threestudio form).
        cfg_form: ``"threestudio"``: ``eps_text + s * (eps_text - eps_uncond)`` (what the paper's
            threestudio code computes; equal to standard CFG with scale ``s + 1``),
            ``"standard"``: ``eps_uncond + s * (eps_text - eps_uncond)``, or ``"csd"``
            (classifier score distillation): ``s * (eps_text - eps_uncond)`` is the whole
            gradient, without ``eps_uncond - eps`` (:mod:`reconstruct.guidance.sds`).
        weighting: ``w(t)`` as a function of ``alpha_bar = alphas_cumprod[t]``: ``"sds"``
            ``1 - alpha_bar``; ``"fantasia3d"`` ``sqrt(alpha_bar) * (1 - alpha_bar)``;
            ``"uniform"`` 1.
        min_step: (start, end) fraction of the training timesteps for the lowest sampled ``t``;
            linearly interpolated from start to end (threestudio's ``[0.05, 0.02]`` schedule).
        max_step: (start, end) fraction for the highest sampled ``t``, annealed the same way.
        anneal_steps: optimisation steps over which start moves to end (0: the end values from
            ``anneal_start`` on).
        anneal_start: step at which annealing begins (start values before it).
        loss_scale: factor on the returned loss (and so on its gradient). The method's own SDS
            weight (paper: 0.01, ``GuidanceConfig.weight``) is applied by stage 1, not here;
            keep 1 unless a backend needs a fixed rescale.
    """

    guidance_scale: float = 35.0
    cfg_form: str = "threestudio"
    weighting: str = "fantasia3d"
    min_step: tuple[float, float] = (0.05, 0.02)
    max_step: tuple[float, float] = (0.50, 0.20)
    anneal_steps: int = 6000
    anneal_start: int = 0
    loss_scale: float = 1.0

    def __post_init__(self) -> None:
        if self.cfg_form not in CFG_FORMS:
            raise TactbenchError(
                f"unknown cfg_form {self.cfg_form!r}; use one of: {', '.join(CFG_FORMS)}"
            )
        if self.weighting not in WEIGHTINGS:
            raise TactbenchError(
                f"unknown SDS weighting {self.weighting!r}; use one of: {', '.join(WEIGHTINGS)}"
            )
        if not self.guidance_scale >= 0.0:
            raise TactbenchError(
                f"guidance scale {self.guidance_scale} is negative; use a value >= 0 (paper: 35)"
            )
        for name in ("min_step", "max_step"):
            pair = getattr(self, name)
            if len(pair) != 2 or not all(0.0 <= float(v) <= 1.0 for v in pair):
                raise TactbenchError(
                    f"{name} {pair!r} must be two fractions in [0, 1] (start, end), "
                    "e.g. (0.05, 0.02)"
                )
        for i, label in ((0, "start"), (1, "end")):
            if self.min_step[i] > self.max_step[i]:
                raise TactbenchError(
                    f"min_step {self.min_step[i]} exceeds max_step {self.max_step[i]} at the "
                    f"{label} of annealing; make min_step <= max_step"
                )
        if self.anneal_steps < 0 or self.anneal_start < 0:
            raise TactbenchError("anneal_steps and anneal_start must be >= 0")

    @classmethod
    def presets(cls) -> dict[str, SDSConfig]:
        """Named settings (``--set guidance.sds=NAME`` picks one).

        * ``paper``: TouchAnything stage 1 (scale 35 threestudio form, fantasia3d weighting,
          t fraction 0.05 -> 0.02 and 0.50 -> 0.20 over 6000 steps).
        * ``paper-stage2``: the refinement stage, fixed t fraction in [0.02, 0.5].
        * ``cpu-fast``: what the CPU prototype with a small pixel-space prior found stable
          (docs/prior.md): standard CFG 7.5, ``sds`` weighting, fixed t fraction [0.02, 0.5];
          the one to use with Stable Diffusion on the CPU.
        * ``prior-cpu-fast``: ``cpu-fast`` with standard CFG 1.5, for the embedded prior, whose
          samples bloat at CFG >= 3 and whose SDS made bottles and mugs fatter at 7.5
          (docs/prior.md).
        """
        cpu_fast = cls(guidance_scale=7.5, cfg_form="standard", weighting="sds",
                       min_step=(0.02, 0.02), max_step=(0.5, 0.5), anneal_steps=0)
        return {
            "paper": cls(),
            "paper-stage2": cls(min_step=(0.02, 0.02), max_step=(0.5, 0.5), anneal_steps=0),
            "cpu-fast": cpu_fast,
            "prior-cpu-fast": dataclasses.replace(cpu_fast, guidance_scale=1.5),
        }

    @classmethod
    def preset(cls, name: str) -> SDSConfig:
        """The settings called ``name`` (TactbenchError names the known ones)."""
        return named(cls.presets(), name, "SDS preset")


@dataclass(frozen=True)
class ViewConfig:
    """The renders SDS sees (:mod:`reconstruct.stage1.guided_views`).

    count: orbit cameras per guided step; size: square render side in pixels (the prior's
    resolution: 32 for the embedded prior, 64 in the paper's latent space).
    normal_px: 0 (the field's own normals) or the finite-difference step of the rendered
    normals in pixels at the nearest camera (0.5: central differences over one pixel, like the
    prior's 2x2-supersampled training renders; never finer than the field's own step).
    touch_mask: (near, far) metres: SDS reaches a surface pixel with weight 0 within near of a
    contact point, rising to 1 at far; (0, 0): everywhere.
    trace_grid: 0 (sphere-trace the field itself) or the vertices per axis of a grid copy of
    the field that the tracing reads instead (:class:`~reconstruct.geometry.GridSDF`; the
    volume rendering around the hit still evaluates the field, with gradients; 64: a 3x
    cheaper render, docs/prior.md); trace_every: guided steps between refreshes of that copy.
    """

    count: int = 2
    size: int = 32
    normal_px: float = 0.0
    touch_mask: tuple[float, float] = (0.0, 0.0)
    trace_grid: int = 64
    trace_every: int = 20

    def __post_init__(self) -> None:
        if self.count < 1 or self.size < 8 or self.normal_px < 0:
            raise TactbenchError("guidance views need count >= 1, size >= 8, normal_px >= 0")
        if not (self.trace_grid == 0 or self.trace_grid >= 16) or self.trace_every < 1:
            raise TactbenchError(f"guidance.views.trace_grid {self.trace_grid}: need 0 (off) "
                                 f"or >= 16 vertices per axis, and trace_every >= 1")
        if not 0 <= self.touch_mask[0] <= self.touch_mask[1]:
            raise TactbenchError(f"guidance.views.touch_mask {self.touch_mask}: need "
                                 "0 <= near <= far metres")


@dataclass(frozen=True)
class GuidanceConfig:
    """All guidance settings of ``touchanything`` (defaults: its ``cpu-fast`` profile).

    backend: "prior" (the embedded normal-map prior: ``assets/prior/prior.pt``, or
        ``prior_weights``), "sd" (Stable Diffusion from the local diffusers folder
        ``sd_model``; normal maps resized to ``sd_resolution`` before the VAE, paper 512) or
        "none" (no SDS: the same fit as ``tactile-only``).
    prompt: None (the object's own prompt, e.g. "a mug") or a text replacing it ("" for the
        empty prompt; the prompt ablation uses "an airplane").
    negative: the prompt of CFG's unconditional branch: "" (the empty prompt, standard CFG)
        or a text in which ``{prompt}`` stands for the prompt, e.g. "a convex hull of
        {prompt}" (a prior trained on convex hulls, docs/prior.md).
    start: the first guided stage-1 step (the paper's warm-up: tactile losses alone before);
        every: steps between guided steps.
    weight: factor on the SDS loss (paper 0.01); grad_ratio: 0, or a cap on |grad SDS| as
        this fraction of |grad tactile| (norms over all parameters); lr_factor: 0 (the SDS
        gradient joins the tactile one in the shared AdamW step) or > 0 (it gets its own AdamW
        state with learning rates lr_factor x the tactile ones: Adam normalises each
        parameter's gradient, so on parameters only SDS reaches a norm cap alone does not bound
        the step; this does).
    levels: 0 (the SDS gradient reaches every hash-grid level) or L: it reaches only the
        table rows of the grid's first L (coarsest) levels and the MLP, so SDS can move the
        surface at the scale of those cells but cannot crumple it finer; the tactile gradient
        reaches every level either way.
    views: the rendered views (:class:`ViewConfig`); sds: the SDS schedule (:class:`SDSConfig`).
    """

    backend: str = "prior"
    prior_weights: str | None = None
    sd_model: str | None = None
    sd_resolution: int = 512
    prompt: str | None = None
    negative: str = ""
    start: int = 500
    every: int = 1
    weight: float = 1.0
    grad_ratio: float = 0.3
    lr_factor: float = 0.0
    levels: int = 0
    views: ViewConfig = field(default_factory=ViewConfig)
    sds: SDSConfig = field(default_factory=lambda: SDSConfig.preset("prior-cpu-fast"))

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise TactbenchError(
                f"unknown guidance {self.backend!r}; use one of: {', '.join(BACKENDS)}")
        if self.start < 0 or self.every < 1:
            raise TactbenchError("guidance.start must be >= 0 and guidance.every >= 1")
        if min(self.weight, self.grad_ratio, self.lr_factor, self.levels) < 0 \
                or self.sd_resolution < 64:
            raise TactbenchError("guidance.weight, grad_ratio, lr_factor and levels must be "
                                 ">= 0, sd_resolution >= 64")

    def guided(self, step: int) -> bool:
        """Whether stage-1 ``step`` takes an SDS step."""
        return step >= self.start and (step - self.start) % self.every == 0
