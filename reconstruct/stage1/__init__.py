"""Stage 1 of TouchAnything: a hash-grid SDF fitted to the touches, optionally guided by SDS.

Data flow: :mod:`~reconstruct.stage1.sampler` (touches -> per-step batches) ->
:mod:`~reconstruct.stage1.tactile_loss` (batch -> terms) and, on guided steps,
:mod:`~reconstruct.stage1.guided_views` (field -> normal maps) ->
:mod:`~reconstruct.stage1.sds_step` (maps -> capped SDS gradient), all driven by
:mod:`~reconstruct.stage1.optimise`; :mod:`~reconstruct.stage1.hull_init` gives the initial
shape and :mod:`~reconstruct.stage1.mesh` the surface. Settings: :mod:`~reconstruct.stage1.config`.
"""

from reconstruct.stage1.config import (
    InitConfig,
    LossWeights,
    MeshingConfig,
    OptimiserConfig,
    SamplerConfig,
    Stage1Config,
)
from reconstruct.stage1.optimise import Stage1Fit, fit_stage1, make_field
from reconstruct.stage1.run import run_stage1
from reconstruct.stage1.sds_step import Guided

__all__ = [
    "Guided",
    "InitConfig",
    "LossWeights",
    "MeshingConfig",
    "OptimiserConfig",
    "SamplerConfig",
    "Stage1Config",
    "Stage1Fit",
    "fit_stage1",
    "make_field",
    "run_stage1",
]
