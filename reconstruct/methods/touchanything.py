"""Method ``touchanything``: stage 1 with score distillation from a shape prior (the paper's).

Guidance (``TouchAnythingConfig.guidance``): ``"prior"`` (default; the embedded normal-map
prior, ``assets/prior/prior.pt`` or ``prior_weights``), ``"sd"`` (Stable Diffusion on the
rendered normal maps, needs ``sd_model``: a local diffusers folder such as a copy of
stabilityai/stable-diffusion-2-1-base) or ``"none"`` (the same as ``tactile-only``). When the
chosen prior cannot be used, :meth:`TouchAnythingMethod.check` (which ``tactbench eval`` calls
once before any job, and ``reconstruct`` calls first) raises a one-line TactbenchError naming
the options, before any optimisation."""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path

import trimesh

from reconstruct.guidance import Guidance, GuidanceConfig, make_guidance
from reconstruct.methods.base import BaseMethod, MethodConfig, ProgressCallback
from reconstruct.methods.stage1 import Stage1Config, fit_stage1, torch_threads
from reconstruct.methods.tactile_only import FALLBACKS, finish_mesh
from reconstruct.observations import TactileObservations
from tactbench.errors import TactbenchError

GUIDANCES = ("prior", "sd", "none")
OPTIONS = ("use --guidance sd --sd-model DIR (a local Stable Diffusion folder) "
           "or --method tactile-only")


def _cpu_fast_stage1() -> Stage1Config:
    """cpu-fast stage 1 with guidance: tactile-only's cpu-fast, then 300 guided steps of
    4 views at 32x32 (the embedded prior's resolution), SDS capped at 0.3 x the tactile
    gradient (PLATFORM.md's guard)."""
    base = Stage1Config.profile("cpu-fast")
    return dataclasses.replace(base, steps=base.steps + 300, warmup_steps=base.steps, views=4,
                               render_size=32, w_sds=1.0, sds_grad_ratio=0.3)


@dataclass(frozen=True)
class TouchAnythingConfig(MethodConfig):
    """Settings of ``touchanything``.

    stage1: stage-1 optimisation (guidance from ``stage1.warmup_steps`` on; docs/methods.md).
    guidance: "prior", "sd" or "none" (module docstring); prior_weights: a ``prior.pt`` for
        "prior" (None: the shipped weights); sd_model: the diffusers folder for "sd";
        guidance_profile: :class:`GuidanceConfig` profile ("paper": CFG 35 threestudio
        form, fantasia3d weighting, annealed t; "cpu-fast": CFG 7.5, fixed t in [0.02, 0.5];
        "prior-cpu-fast": the same with CFG 1.5) or None: the backend's own ("prior":
        prior-cpu-fast, "sd" and "none": cpu-fast); guidance_scale: None (the profile's) or a
        CFG scale replacing it.
    sd_resolution: side the normal maps are resized to before the VAE (paper 512).
    prompt: None (the object's own prompt, e.g. "a mug") or a text that replaces it ("" for the
        empty prompt; the prompt ablation: ``--set prompt="an airplane"``).
    fallback: as in ``tactile-only``.
    """

    stage1: Stage1Config = field(default_factory=_cpu_fast_stage1)
    guidance: str = "prior"
    prior_weights: str | None = None
    sd_model: str | None = None
    guidance_profile: str | None = None
    guidance_scale: float | None = None
    sd_resolution: int = 512
    prompt: str | None = None
    fallback: str = "hull"

    def __post_init__(self) -> None:
        if self.guidance not in GUIDANCES:
            raise TactbenchError(
                f"unknown guidance {self.guidance!r}; use one of: {', '.join(GUIDANCES)}")
        if self.fallback not in FALLBACKS:
            raise TactbenchError(
                f"unknown fallback {self.fallback!r}; use one of: {', '.join(FALLBACKS)}")
        GuidanceConfig.profile(self.resolved_guidance_profile)  # raises naming the known ones

    @property
    def resolved_guidance_profile(self) -> str:
        """``guidance_profile``, or the backend's own when None (class docstring)."""
        if self.guidance_profile is not None:
            return self.guidance_profile
        return "prior-cpu-fast" if self.guidance == "prior" else "cpu-fast"

    @classmethod
    def profiles(cls) -> dict[str, TouchAnythingConfig]:
        return {
            "cpu-fast": cls(),
            "paper": cls(stage1=Stage1Config.profile("paper"), guidance_profile="paper"),
        }


class TouchAnythingMethod(BaseMethod):
    """TouchAnything stage 1: tactile losses plus SDS guidance on rendered normal maps."""

    name = "touchanything"
    config_cls = TouchAnythingConfig

    def __init__(self, guidance: Guidance | None = None) -> None:
        """``guidance``: a ready backend to use instead of building one from the config."""
        self._given = guidance
        self._cache: dict[tuple, Guidance] = {}

    @classmethod
    def check(cls, config: TouchAnythingConfig) -> None:
        """Raise a one-line TactbenchError when ``config``'s guidance cannot be used at all."""
        if config.guidance == "prior":
            from reconstruct.guidance.prior.model import load_prior

            try:
                load_prior(config.prior_weights)
            except TactbenchError as err:
                raise TactbenchError(f"touchanything --guidance prior: {err}; or {OPTIONS}"
                                     ) from None
        elif config.guidance == "sd":
            if not config.sd_model:
                raise TactbenchError(f"touchanything --guidance sd needs --sd-model DIR; "
                                     f"{OPTIONS}")
            from reconstruct.guidance.stable_diffusion import SUBFOLDERS, require_diffusers

            require_diffusers()
            path = Path(config.sd_model).expanduser()
            missing = [s for s in SUBFOLDERS if not (path / s).is_dir()]
            if not path.is_dir() or missing:
                what = "is not a folder" if not path.is_dir() else "lacks " + ", ".join(missing)
                raise TactbenchError(
                    f"--sd-model '{config.sd_model}' {what}; pass a local diffusers Stable "
                    f"Diffusion folder with {', '.join(SUBFOLDERS)}")

    def guidance_for(self, config: TouchAnythingConfig) -> Guidance:
        """The backend of ``config`` (built once per method instance and settings)."""
        if self._given is not None:
            return self._given
        key = (config.guidance, config.prior_weights, config.sd_model,
               config.resolved_guidance_profile,
               config.guidance_scale, config.sd_resolution)
        if key not in self._cache:
            self.check(config)
            gcfg = GuidanceConfig.profile(config.resolved_guidance_profile)
            if config.guidance_scale is not None:
                gcfg = dataclasses.replace(gcfg, guidance_scale=float(config.guidance_scale))
            kwargs: dict = {"config": gcfg}
            if config.guidance == "sd":
                kwargs.update(sd_model=config.sd_model, resolution=config.sd_resolution)
            elif config.guidance == "prior":
                kwargs.update(weights=config.prior_weights)
            else:
                kwargs = {}
            self._cache[key] = make_guidance(config.guidance, **kwargs)
        return self._cache[key]

    def reconstruct(
        self,
        obs: TactileObservations,
        prompt: str,
        seed: int,
        config: TouchAnythingConfig,
        progress: ProgressCallback | None = None,
    ) -> trimesh.Trimesh:
        guidance = self.guidance_for(config)  # fails clearly before any optimisation
        prompt = prompt if config.prompt is None else config.prompt
        start = time.perf_counter()
        with torch_threads(config.stage1.threads):
            fld, bound, hist = fit_stage1(obs, guidance, prompt, config.stage1, seed, progress)
            self.report(progress, 0.9, "marching cubes")
            mesh = finish_mesh(fld, bound, obs, hist, config.stage1, config.fallback, seed,
                               time.perf_counter() - start)
        guided = [h for h in hist if "sds_scale" in h]
        if guided:
            mesh.metadata["stage1"]["sds_scale_last"] = round(guided[-1]["sds_scale"], 6)
        mesh.metadata["stage1"]["prompt"] = prompt
        self.report(progress, 1.0, f"done: {len(mesh.faces)} faces")
        return mesh
