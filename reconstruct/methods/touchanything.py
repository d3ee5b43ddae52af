"""Method ``touchanything``: stage 1 with score distillation from a 2D diffusion prior (paper).

Guidance (``TouchAnythingConfig.guidance``, a :class:`~reconstruct.guidance.GuidanceConfig`):
backend ``"prior"`` (default; the embedded normal-map prior, ``assets/prior/prior.pt`` or
``guidance.prior_weights``), ``"sd"`` (Stable Diffusion on the rendered normal maps, needs
``guidance.sd_model``: a local diffusers folder such as a copy of
stabilityai/stable-diffusion-2-1-base; on the CPU use ``--set guidance.sds=cpu-fast``) or
``"none"`` (the same fit as ``tactile-only``). When the chosen backend cannot be used,
:meth:`TouchAnythingMethod.check` (which ``tactbench eval`` calls once before any job, and
``reconstruct`` calls first) raises a one-line TactbenchError naming the options, before any
optimisation."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import trimesh

from reconstruct.guidance import Guidance, GuidanceConfig, SDSConfig, build_guidance
from reconstruct.methods.base import BaseMethod, MethodConfig, ProgressCallback
from reconstruct.observations import TactileObservations
from reconstruct.stage1 import Guided, Stage1Config, run_stage1
from reconstruct.stage2 import Stage2Config, run_stage2
from tactbench.errors import TactbenchError

OPTIONS = ("use --guidance sd --sd-model DIR (a local Stable Diffusion folder) "
           "or --method tactile-only")
GUIDED_STEPS = 200
"""cpu-fast: guided steps after tactile-only's cpu-fast fit."""
GUIDED_BAND_SAMPLES = 8
"""cpu-fast: NeuS sections per ray of the guided renders (the renderer's profile has 16)."""


def _cpu_fast_stage1() -> Stage1Config:
    """tactile-only's cpu-fast fit, then ``GUIDED_STEPS`` more steps for the guidance, whose
    renders take ``GUIDED_BAND_SAMPLES`` sections per ray."""
    base = Stage1Config.profile("cpu-fast")
    opt = dataclasses.replace(base.optimiser, steps=base.optimiser.steps + GUIDED_STEPS)
    renderer = dataclasses.replace(base.renderer, band_samples=GUIDED_BAND_SAMPLES)
    return dataclasses.replace(base, optimiser=opt, renderer=renderer)


@dataclass(frozen=True)
class TouchAnythingConfig(MethodConfig):
    """Settings of ``touchanything``.

    stage1: the stage-1 fit (:class:`Stage1Config`; docs/methods.md); guidance: every guidance
    setting (:class:`GuidanceConfig`: backend, prompt, when and how strongly SDS acts, the
    views it sees, the SDS schedule); stage2: the DMTet refinement after stage 1
    (:class:`Stage2Config`; ``stage2.steps=0`` skips it). cpu-fast: 500 tactile steps, then
    200 guided steps of 2 views at 32x32 (the embedded prior's resolution; traced on a 64^3
    grid copy of the field, 8 NeuS sections per ray), SDS capped at 0.3 x the tactile gradient
    (docs/prior.md), CFG 1.5; then stage 2's cpu-fast profile.
    """

    stage1: Stage1Config = field(default_factory=_cpu_fast_stage1)
    guidance: GuidanceConfig = field(default_factory=GuidanceConfig)
    stage2: Stage2Config = field(default_factory=Stage2Config)

    @classmethod
    def profiles(cls) -> dict[str, TouchAnythingConfig]:
        paper_guidance = GuidanceConfig(
            start=1000, weight=0.01, grad_ratio=0.0,
            views=dataclasses.replace(GuidanceConfig().views, count=8, size=64, trace_grid=0),
            sds=SDSConfig.preset("paper"))
        return {
            "cpu-fast": cls(),
            "paper": cls(stage1=Stage1Config.profile("paper"), guidance=paper_guidance,
                         stage2=Stage2Config.profile("paper")),
        }


class TouchAnythingMethod(BaseMethod):
    """TouchAnything: stage 1 (tactile losses plus SDS guidance on rendered normal maps), then
    stage 2 (DMTet refinement of that surface)."""

    name = "touchanything"
    config_cls = TouchAnythingConfig

    def __init__(self, guidance: Guidance | None = None) -> None:
        """``guidance``: a ready backend to use instead of building one from the config."""
        self._given = guidance
        self._cache: dict[tuple, Guidance] = {}

    @classmethod
    def check(cls, config: TouchAnythingConfig) -> None:
        """Raise a one-line TactbenchError when ``config``'s guidance cannot be used at all."""
        g = config.guidance
        if g.backend == "prior":
            from reconstruct.guidance.prior.model import load_prior

            try:
                load_prior(g.prior_weights)
            except TactbenchError as err:
                raise TactbenchError(f"touchanything --guidance prior: {err}; or {OPTIONS}"
                                     ) from None
        elif g.backend == "sd":
            if not g.sd_model:
                raise TactbenchError(f"touchanything --guidance sd needs --sd-model DIR; "
                                     f"{OPTIONS}")
            from reconstruct.guidance.stable_diffusion import SUBFOLDERS, require_diffusers

            require_diffusers()
            path = Path(g.sd_model).expanduser()
            missing = [s for s in SUBFOLDERS if not (path / s).is_dir()]
            if not path.is_dir() or missing:
                what = "is not a folder" if not path.is_dir() else "lacks " + ", ".join(missing)
                raise TactbenchError(
                    f"--sd-model '{g.sd_model}' {what}; pass a local diffusers Stable "
                    f"Diffusion folder with {', '.join(SUBFOLDERS)}")

    def guidance_for(self, config: TouchAnythingConfig) -> Guidance:
        """The backend of ``config`` (built once per method instance and settings)."""
        if self._given is not None:
            return self._given
        g = config.guidance
        key = (g.backend, g.prior_weights, g.sd_model, g.sd_resolution, g.sds)
        if key not in self._cache:
            self.check(config)
            self._cache[key] = build_guidance(g)
        return self._cache[key]

    def reconstruct(
        self,
        obs: TactileObservations,
        prompt: str,
        seed: int,
        config: TouchAnythingConfig,
        progress: ProgressCallback | None = None,
    ) -> trimesh.Trimesh:
        backend = self.guidance_for(config)  # fails clearly before any optimisation
        g = config.guidance
        prompt = prompt if g.prompt is None else g.prompt
        guided = Guided(backend, prompt, g)
        mesh, fit = run_stage1(obs, config.stage1, seed, guided, progress)
        sds_steps = [h for h in fit.history if "sds_scale" in h]
        if sds_steps:
            mesh.metadata["stage1"]["sds_scale_last"] = round(sds_steps[-1]["sds_scale"], 6)
        mesh.metadata["stage1"]["prompt"] = prompt
        return run_stage2(obs, fit, mesh, config.stage2, seed, config.stage1.threads,
                          config.stage1.bound_margin, guided, progress)
