"""Stage 2 after stage 1, as ``touchanything`` runs it: refine the stage-1 fit's SDF with DMTet
and return the final mesh, carrying both stages' records and the stage-1 mesh."""

from __future__ import annotations

import trimesh

from reconstruct.methods.base import ProgressCallback, add_note
from reconstruct.observations import TactileObservations
from reconstruct.stage1.mesh import last_values
from reconstruct.stage1.optimise import Stage1Fit
from reconstruct.stage1.sds_step import Guided
from reconstruct.stage2.config import Stage2Config
from reconstruct.stage2.optimise import refine
from reconstruct.threads import torch_threads


def run_stage2(obs: TactileObservations, fit: Stage1Fit, stage1: trimesh.Trimesh,
               config: Stage2Config, seed: int, threads: int, margin: float,
               guided: Guided | None = None, progress: ProgressCallback | None = None
               ) -> trimesh.Trimesh:
    """The stage-2 mesh (world metres) refined from ``fit``; ``stage1``: the stage-1 mesh,
    kept as ``metadata["stage_meshes"]["stage1"]`` with its record ``metadata["stage1"]``
    beside the new ``metadata["stage2"]`` (seconds, grid size, last logged terms). With
    ``config.steps = 0``, or when stage 1 fell back to the hull, ``stage1`` itself."""
    if config.steps == 0:
        return stage1
    if stage1.metadata["stage1"].get("fallback"):  # the hull: no surface to refine
        return add_note(stage1, "stage 2 skipped: stage 1 found no surface")
    with torch_threads(threads):
        mesh, record = refine(obs, fit.field.sdf, fit.bound, config, seed, guided, margin,
                              progress)
    history = record.pop("history")
    record["last"] = {k: round(float(v), 6) for k, v in last_values(history).items()}
    mesh.metadata.update(stage1=stage1.metadata["stage1"], stage2=record,
                         stage_meshes={"stage1": stage1})
    return mesh
