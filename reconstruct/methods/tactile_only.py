"""Method ``tactile-only``: TouchAnything stage 1 with no guidance (the paper's ablation)."""

from __future__ import annotations

from dataclasses import dataclass, field

import trimesh

from reconstruct.methods.base import BaseMethod, MethodConfig, ProgressCallback
from reconstruct.observations import TactileObservations
from reconstruct.stage1 import Stage1Config, run_stage1


@dataclass(frozen=True)
class TactileOnlyConfig(MethodConfig):
    """Settings of ``tactile-only``: stage1, the stage-1 fit (:class:`Stage1Config`; profiles
    in docs/methods.md)."""

    stage1: Stage1Config = field(default_factory=Stage1Config)

    @classmethod
    def profiles(cls) -> dict[str, TactileOnlyConfig]:
        return {name: cls(stage1=cfg) for name, cfg in Stage1Config.profiles().items()}


class TactileOnlyMethod(BaseMethod):
    """TouchAnything stage 1 from the touches alone (hash-grid SDF, tactile losses, no prior)."""

    name = "tactile-only"
    config_cls = TactileOnlyConfig

    def reconstruct(
        self,
        obs: TactileObservations,
        prompt: str,
        seed: int,
        config: TactileOnlyConfig,
        progress: ProgressCallback | None = None,
    ) -> trimesh.Trimesh:
        return run_stage1(obs, config.stage1, seed, None, progress)[0]
