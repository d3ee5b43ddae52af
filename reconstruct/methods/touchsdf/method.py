"""Method ``touchsdf``: category auto-decoder, latent fitted to the touches, marching cubes."""

from __future__ import annotations

import re
import time

import numpy as np
import trimesh

from reconstruct.methods.base import BaseMethod, ProgressCallback, add_note
from reconstruct.methods.hull import convex_hull
from reconstruct.methods.touchsdf.config import ALL_MODEL, TouchSDFConfig
from reconstruct.methods.touchsdf.fit import fit_code
from reconstruct.methods.touchsdf.mesh import decode_mesh
from reconstruct.methods.touchsdf.model import TrainedModel, load_model, weights_dir
from reconstruct.observations import TactileObservations
from reconstruct.threads import torch_threads
from tactbench.errors import TactbenchError


def trained_categories() -> tuple[str, ...]:
    """The categories with their own shipped decoder (``assets/touchsdf/<category>.npz``)."""
    return tuple(sorted(p.stem for p in weights_dir().glob("*.npz") if p.stem != ALL_MODEL))


def category_of(prompt: str, weights: str = "category") -> str:
    """The decoder to use: ``weights`` if it names one, else the one category the prompt
    names, else (no category or several) the all-category decoder ``all``."""
    CATEGORIES = trained_categories()  # noqa: N806 - read once per call
    has_all = (weights_dir() / f"{ALL_MODEL}.npz").is_file()
    if weights != "category":
        if weights not in CATEGORIES and not (weights == ALL_MODEL and has_all):
            raise TactbenchError(
                f"touchsdf weights '{weights}' is not a trained decoder; use 'category' or one of "
                f"{', '.join((*CATEGORIES, ALL_MODEL) if has_all else CATEGORIES)}")
        return weights
    words = re.findall(r"[a-z]+", str(prompt).lower())
    found = [c for c in CATEGORIES if c in words or f"{c}s" in words]
    if len(found) == 1:
        return found[0]
    if not has_all:
        raise TactbenchError(
            f"touchsdf needs exactly one category ({', '.join(CATEGORIES)}) in the prompt, got "
            f"{prompt!r}, and the all-category decoder {ALL_MODEL}.npz is missing; give a "
            "prompt such as 'a mug' or train it with `tactbench baseline train touchsdf "
            "--categories all`")
    return ALL_MODEL


class TouchSDFMethod(BaseMethod):
    """TouchSDF-style baseline: optimise a DeepSDF code (and scale/offset) to fit the touches."""

    name = "touchsdf"
    config_cls = TouchSDFConfig

    def __init__(self) -> None:
        self._models: dict[str, TrainedModel] = {}

    def model(self, category: str) -> TrainedModel:
        """The shipped model of ``category`` (loaded once per method instance)."""
        if category not in self._models:
            self._models[category] = load_model(category)
        return self._models[category]

    def reconstruct(
        self,
        obs: TactileObservations,
        prompt: str,
        seed: int,
        config: TouchSDFConfig,
        progress: ProgressCallback | None = None,
    ) -> trimesh.Trimesh:
        start = time.monotonic()
        model = self.model(category_of(prompt, config.weights))
        points, normals = obs.subsample(config.pool_points, seed)
        if len(points) < 4:
            raise ValueError(f"touchsdf needs contact points, got {len(points)}")

        def sub(fraction: float, message: str) -> None:
            self.report(progress, 0.9 * fraction, message)

        with torch_threads(config.threads):
            fit = fit_code(model.decoder, model.mean_code, points, normals, config, seed, sub)
            self.report(progress, 0.9, "marching cubes")
            mesh = decode_mesh(model.decoder, fit.code, config.resolution, config.min_component)
        if len(mesh.faces) == 0:
            if config.fallback != "hull":
                raise ValueError("the fitted code decodes to no surface")
            mesh = convex_hull(points)
            return add_note(mesh, "touchsdf decoded no surface; fell back to the convex hull")
        world = trimesh.Trimesh(fit.to_world(mesh.vertices), np.asarray(mesh.faces),
                                process=False)
        world.metadata["touchsdf"] = {
            "category": model.category,
            "scale_m": round(fit.scale, 6),
            "translation_m": [round(float(v), 6) for v in fit.translation],
            "loss": round(fit.loss, 6),
            "initial_loss": round(fit.initial_loss, 6),
            "seconds": round(time.monotonic() - start, 2),
        }
        self.report(progress, 1.0, f"done: touch loss {fit.initial_loss:.4f} -> {fit.loss:.4f}")
        return world
