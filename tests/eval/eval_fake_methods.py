"""Methods that misbehave on purpose, registered by the tests through a patched registry."""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import trimesh

from reconstruct.methods.base import BaseMethod, MethodConfig, add_note
from reconstruct.methods.hull import convex_hull


@dataclass(frozen=True)
class FakeConfig(MethodConfig):
    """No settings."""


class EmptyMethod(BaseMethod):
    """Returns an empty mesh."""

    name = "empty"
    config_cls = FakeConfig

    def reconstruct(self, obs, prompt, seed, config, progress=None):
        return trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=int))


class BoomMethod(BaseMethod):
    """Raises."""

    name = "boom"
    config_cls = FakeConfig

    def reconstruct(self, obs, prompt, seed, config, progress=None):
        raise RuntimeError(f"cannot handle {prompt}")


class InterruptMethod(BaseMethod):
    """Hull, but Ctrl-C on the object named in $TB_INTERRUPT_ON while that variable is set."""

    name = "interrupt"
    config_cls = FakeConfig

    def reconstruct(self, obs, prompt, seed, config, progress=None):
        if os.environ.get("TB_INTERRUPT_ON") == prompt:
            raise KeyboardInterrupt
        return convex_hull(obs.points)


class SpyMethod(BaseMethod):
    """Hull, noting the types of what it was given."""

    name = "spy"
    config_cls = FakeConfig

    def observe(self, touches, sensor, perception="oracle"):
        self.seen = (type(touches).__name__, sorted(sensor), perception)
        return super().observe(touches, sensor, perception)

    def reconstruct(self, obs, prompt, seed, config, progress=None):
        if progress is not None:
            progress(0.5, "half way")
        return add_note(convex_hull(obs.points), f"saw {self.seen} prompt={prompt!r}")


class TwoStageMethod(BaseMethod):
    """The hull, with a shrunken hull as its "stage 1" (records and mesh in the metadata)."""

    name = "two-stage"
    config_cls = FakeConfig

    def reconstruct(self, obs, prompt, seed, config, progress=None):
        mesh = convex_hull(obs.points)
        first = mesh.copy()
        first.vertices = 0.5 * (first.vertices - first.centroid) + first.centroid
        mesh.metadata.update(stage1={"seconds_fit": 1.5}, stage2={"seconds": 0.5},
                             stage_meshes={"stage1": first})
        return mesh
