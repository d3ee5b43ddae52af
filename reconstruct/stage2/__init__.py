"""Stage 2 of TouchAnything: DMTet refinement of the stage-1 surface (docs/methods.md)."""

from reconstruct.stage2.config import Stage2Config, Stage2Weights
from reconstruct.stage2.optimise import DMTet, refine
from reconstruct.stage2.run import run_stage2

__all__ = ["DMTet", "Stage2Config", "Stage2Weights", "refine", "run_stage2"]
