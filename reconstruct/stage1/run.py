"""Stage 1 from observations to a mesh, as the ``tactile-only`` and ``touchanything`` plugins
run it: a fixed torch-thread count, the fit, marching cubes, progress."""

from __future__ import annotations

import time

import trimesh

from reconstruct.methods.base import ProgressCallback, report
from reconstruct.observations import TactileObservations
from reconstruct.stage1.config import Stage1Config
from reconstruct.stage1.mesh import stage1_mesh
from reconstruct.stage1.optimise import Stage1Fit, fit_stage1
from reconstruct.stage1.sds_step import Guided
from reconstruct.threads import torch_threads


def run_stage1(obs: TactileObservations, config: Stage1Config, seed: int,
               guided: Guided | None = None, progress: ProgressCallback | None = None
               ) -> tuple[trimesh.Trimesh, Stage1Fit]:
    """The stage-1 mesh (world metres) of ``obs`` and the fit it came from."""
    start = time.perf_counter()
    with torch_threads(config.threads):
        fit = fit_stage1(obs, config, seed, guided, progress)
        report(progress, 0.9, "marching cubes")
        mesh = stage1_mesh(fit, obs, config.meshing, seed, time.perf_counter() - start)
    report(progress, 1.0, f"done: {len(mesh.faces)} faces")
    return mesh, fit
